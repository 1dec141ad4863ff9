"""Write the ROS 2 fixture of `import` with the official MCAP writer (mcap, mcap-ros2-support).

A mobile IMU (sensor_msgs/msg/Imu, MagneticField, FluidPressure, Temperature on their own topics,
one stamp per sample at 200 Hz) and a reference IMU (MagneticField, FluidPressure, Temperature at
50 Hz), written in a shuffled log order, with one duplicated stamp, a gap, an Imu stamp without its
magnetometer message, and an unrelated topic. Beside it, what `import` must write: the contract's
columns and units (tesla -> mGs x 1e7, Pa -> mbar / 100), sorted by stamp, every value as Python's
repr (which round-trips an IEEE double exactly).

    python ros2_fixture.py OUT_DIR   (pipelines/ros2-fixture.sh makes the virtual environment)
"""
import csv
import math
import random
import sys
from pathlib import Path

from mcap_ros2.writer import Writer

SEP = "=" * 80 + "\n"
HEADER_DEFS = (SEP + "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
               + SEP + "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n")
VECTOR3_DEF = SEP + "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
QUATERNION_DEF = SEP + "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
# each message's definition as ROS 2 concatenates it: its fields, then every type it uses
DEFS = {
    "sensor_msgs/msg/Imu": "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\n"
    "float64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\n"
    "float64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\n"
    "float64[9] linear_acceleration_covariance\n" + HEADER_DEFS + QUATERNION_DEF + VECTOR3_DEF,
    "sensor_msgs/msg/MagneticField": "std_msgs/Header header\ngeometry_msgs/Vector3 magnetic_field\n"
    "float64[9] magnetic_field_covariance\n" + HEADER_DEFS + VECTOR3_DEF,
    "sensor_msgs/msg/FluidPressure": "std_msgs/Header header\nfloat64 fluid_pressure\nfloat64 variance\n"
    + HEADER_DEFS,
    "sensor_msgs/msg/Temperature": "std_msgs/Header header\nfloat64 temperature\nfloat64 variance\n"
    + HEADER_DEFS,
    "std_msgs/msg/String": "string data\n",
}
SEC0 = 1_734_500_000  # the recording's first second (a UNIX time, as a ROS 2 clock gives)


def header(stamp_ns, frame):
    return {"stamp": {"sec": stamp_ns // 10**9, "nanosec": stamp_ns % 10**9}, "frame_id": frame}


def environment(prefix, ns, h, mag, pa, temp, delays):
    """An IMU's MagneticField (left out when `mag` is None), FluidPressure and Temperature messages
    at stamp `ns`, each logged its own delay (ns) later."""
    out = []
    if mag is not None:
        out.append((ns + delays[0], prefix + "/mag", "sensor_msgs/msg/MagneticField", {
            "header": h, "magnetic_field": dict(zip("xyz", mag)), "magnetic_field_covariance": [0.0] * 9}))
    out.append((ns + delays[1], prefix + "/pressure", "sensor_msgs/msg/FluidPressure", {
        "header": h, "fluid_pressure": pa, "variance": 0.0}))
    out.append((ns + delays[2], prefix + "/temperature", "sensor_msgs/msg/Temperature", {
        "header": h, "temperature": temp, "variance": 0.0}))
    return out


def t_of(stamp_ns):
    """The t column `import` writes: sec + nanosec * 1e-9, in that order of operations."""
    return float(stamp_ns // 10**9) + float(stamp_ns % 10**9) * 1e-9


def main(out):
    rng = random.Random(20261218)
    out.mkdir(parents=True, exist_ok=True)
    msgs = []  # (log_time_ns, topic, type, message)
    mobile, ref = [], []
    step = 5_000_000  # 200 Hz
    k_stamps = [k for k in range(800) if not 300 <= k < 310]  # a 50 ms gap
    no_mag = 123  # an Imu stamp whose magnetometer message is missing
    for k in k_stamps:
        ns = SEC0 * 10**9 + 250_000_000 + k * step
        acc = [rng.gauss(0, 0.05), rng.gauss(0, 0.05), 9.80665 + rng.gauss(0, 0.05)]
        gyr = [rng.gauss(0, 0.002) for _ in range(3)]
        mag_t = [rng.gauss(2.0e-5, 1e-7), rng.gauss(-0.5e-5, 1e-7), rng.gauss(4.1e-5, 1e-7)]
        pa = 100_812.5 + rng.gauss(0, 3.0)
        temp = 21.5 + 0.001 * k
        h = header(ns, "imu_link")
        msgs.append((ns + 700_000, "/mobile/imu", "sensor_msgs/msg/Imu", {
            "header": h,
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
            "orientation_covariance": [-1.0] + [0.0] * 8,
            "angular_velocity": dict(zip("xyz", gyr)),
            "angular_velocity_covariance": [0.0] * 9,
            "linear_acceleration": dict(zip("xyz", acc)),
            "linear_acceleration_covariance": [0.0] * 9,
        }))
        msgs += environment("/mobile", ns, h, mag_t if k != no_mag else None, pa, temp,
                            (800_000, 900_000, 950_000))
        if k != no_mag:
            mobile.append([t_of(ns)] + acc + gyr + [m * 1e7 for m in mag_t] + [pa / 100.0, temp])
        if k % 4 == 0:  # the reference IMU at 50 Hz, on its own clock and frame
            rns = ns + 1_234_567
            rmag = [rng.gauss(1.9e-5, 1e-7), rng.gauss(-0.4e-5, 1e-7), rng.gauss(4.0e-5, 1e-7)]
            rpa = 100_820.0 + rng.gauss(0, 3.0)
            rtemp = 20.0 - 0.002 * k
            rh = header(rns, "ref_link")
            msgs += environment("/ref", rns, rh, rmag, rpa, rtemp, (500_000, 600_000, 700_000))
            ref.append([t_of(rns)] + [m * 1e7 for m in rmag] + [rpa / 100.0, rtemp])
        if k % 100 == 0:
            msgs.append((ns, "/chatter", "std_msgs/msg/String", {"data": f"sample {k}"}))
    # one Imu message sent twice (the same stamp and values): written once
    dup = next(m for m in msgs if m[1] == "/mobile/imu" and m[3]["header"] == header(SEC0 * 10**9 + 250_000_000 + 450 * step, "imu_link"))
    msgs.append((dup[0] + 3_000_000, dup[1], dup[2], dup[3]))
    # the log order is not the stamp order: shuffle within blocks of 40 messages
    for i in range(0, len(msgs), 40):
        block = msgs[i:i + 40]
        rng.shuffle(block)
        msgs[i:i + 40] = block
    with open(out / "imu.mcap", "wb") as f:
        w = Writer(f)
        schemas = {name: w.register_msgdef(name, text) for name, text in DEFS.items()}
        for log_ns, topic, typ, msg in msgs:
            w.write_message(topic, schemas[typ], msg, log_time=log_ns, publish_time=log_ns)
        w.finish()
    cols_m = ["t", "acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z", "mag_x", "mag_y", "mag_z",
              "pressure", "temperature"]
    cols_r = ["t", "mag_x", "mag_y", "mag_z", "pressure", "temperature"]
    for name, cols, rows in [("expected_imu_mobile.csv", cols_m, mobile), ("expected_imu_ref.csv", cols_r, ref)]:
        rows.sort(key=lambda r: r[0])
        with open(out / name, "w", newline="") as f:
            wr = csv.writer(f, lineterminator="\n")
            wr.writerow(cols)
            for r in rows:
                assert all(math.isfinite(x) for x in r)
                wr.writerow([repr(x) for x in r])
    print(f"ros2_fixture: {out / 'imu.mcap'}: {len(msgs)} messages, {len(mobile)} mobile and {len(ref)} reference rows")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "tests/data/ros2"))
