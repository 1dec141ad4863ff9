#!/usr/bin/env bash
# Summarise simulated campaigns as Markdown: what each campaign folder holds.
# usage: pipelines/demo-report.sh OUT_DIR CAMPAIGN...
set -euo pipefail
out=$1; shift
# campaigns with a truth/ were simulated; without one they are recordings scored at the crossings alone
simulated=0
for c in "$@"; do [ -d "$out/$c/truth" ] && simulated=$((simulated + 1)); done
if [ "$simulated" -gt 0 ]; then
  echo "# Demo campaigns"
  echo
  echo "Simulated with \`simulate\` from \`configs/campaigns/*.toml\` (seed values as defaults, see docs/campaign-config.md),"
else
  echo "# Recorded campaigns"
  echo
  echo "Recorded by another chain (campaign.toml and raw/ only, no truth: every figure is the MQA at the camera's"
  echo "control-point crossings, and NEES and yaw against the truth are empty),"
fi
echo "then \`sync\`, \`milps-extract\`, \`baseline-lsq\` (four-tag campaigns), \`fuse\` (dead reckoning and the Kalman methods) and"
echo "\`evaluate\` (pipelines/campaign.mk). Seed values: SPEC section 12 (Tables 7.6–7.16)."
echo
echo "| campaign | route | reverse | last crossing (s, reference clock) | crossings | UWB readings | camera events |"
echo "| --- | --- | --- | --- | --- | --- | --- |"
for c in "$@"; do
  d=$out/$c
  route=$(grep -m1 '^route' "$d/campaign.toml" | sed 's/.*= *"\(.*\)"/\1/')
  rev=$(grep -m1 '^reverse' "$d/campaign.toml" | sed 's/.*= *//')
  rows() { if [ -f "$1" ]; then echo $(($(wc -l < "$1") - 1)); else echo "—"; fi; }
  if [ -f "$d/truth/crossings.csv" ]; then
    cross=$(rows "$d/truth/crossings.csv"); dur=$(tail -n 1 "$d/truth/crossings.csv" | cut -d, -f1)
  else
    cross=$(grep -c ',control_point,' "$d/raw/camera_events.csv" || true); dur="—"
  fi
  uwb=$(rows "$d/raw/uwb.csv")
  cam=$(($(wc -l < "$d/raw/camera_events.csv") - 1))
  echo "| $c | $route | $rev | ${dur} | $cross | $uwb | $cam |"
done

echo
echo "## Clock models (sync) and MILPS cycles (milps-extract)"
echo
echo "| campaign | clock | offset (s) | drift (ppm) | ties | rms residual (ms) | MILPS cycles | kappa s1 (mGs·m³) |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- |"
for c in "$@"; do
  d=$out/$c
  n=$(sed -nE 's/.*: ([0-9]+) cycles written.*/\1/p' "$d/milps/extract.log" 2>/dev/null || true)
  k=$(awk -F, '$1=="s1"{printf "%.2f", $2}' "$d/milps/kappa.csv" 2>/dev/null || true)
  tail -n +2 "$d/synced/clock_models.csv" | while IFS=, read -r clock off drift ties rms; do
    printf '| %s | %s | %.6f | %.2f | %s | %s | %s | %s |\n' "$c" "$clock" "$off" "$drift" "$ties" "$(awk -v r="$rms" 'BEGIN{printf "%.2f", r * 1000}')" "$n" "$k"
  done
done

# seed Tables 7.6-7.9 (SPEC section 12): DR xy, DR z, z with barometer
seed() { case $1 in t1) echo "1.38 2.33 0.17";; t2) echo "5.50 1.62 0.15";; t1r) echo "1.63 1.75 0.13";; t2r) echo "1.20 2.50 0.11";; *) echo "- - -";; esac; }
val() { awk -F, -v m="$2" 'NR==1{for(i=1;i<=NF;i++)h[$i]=i; next} $h["method"]==m{printf "%.2f", $h["'"$3"'"]}' "$1/eval/summary.csv"; }
echo
echo "## Dead reckoning (seed Tables 7.6–7.9, DR columns; MQA at the control points, m)"
echo
echo "| campaign | DR xy seed | DR xy ours | DR z seed | DR z ours | z_baro seed | z_baro ours | strapdown xy ours | NEES xy (DR) |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"
for c in "$@"; do
  d=$out/$c
  [ -f "$d/eval/summary.csv" ] || continue
  read -r sxy sz sb <<< "$(seed "$c")"
  echo "| $c | $sxy | $(val "$d" dr mqa_xy_m) | $sz | $(val "$d" dr mqa_z_m) | $sb | $(val "$d" dr+baro mqa_z_m) | $(val "$d" strapdown mqa_xy_m) | $(awk -F, 'NR==1{for(i=1;i<=NF;i++)h[$i]=i; next} $h["method"]=="dr"{v=$h["nees_xy"]; if (v=="") printf "—"; else printf "%.3f", v}' "$d/eval/summary.csv") |"
done
echo
echo "t3 and t3r carry the corrupted gyro z-rate of seed 7.4.3 (their seed values are the yaw of Table 7.15/7.16,"
echo "which needs the baseline fusion). NEES per degree of freedom against the truth: 1 is consistent, below 1"
echo "the covariance (5.52) is pessimistic."

echo
echo "## Baselines (baseline-lsq, route 3; docs/baseline.md)"
echo
for c in "$@"; do
  log=$out/$c/baselines/lsq.log
  [ -f "$log" ] && echo "- $c: $(sed -E 's/^baseline-lsq: //; s/; wrote .*//' "$log")"
done

# seed Tables 7.6-7.13: UWB xy, MILPS xy, UWB z, MILPS z, AKF xy, AKF z
seedk() { case $1 in t1) echo "0.72 0.62 0.57 0.36 0.66 0.36";; t2) echo "0.89 0.67 1.84 0.13 1.10 0.51";; t1r) echo "1.02 0.73 1.53 0.34 0.75 0.82";; t2r) echo "0.74 0.91 0.72 0.35 0.92 0.35";; *) echo "- - - - - -";; esac; }
echo
echo "## IMU/UWB and IMU/MILPS (seed Tables 7.6–7.9 and the IKF/AKF comparison 7.10–7.13; MQA, m)"
echo
echo "| campaign | UWB xy seed | UWB xy ours | +smooth | UWB z seed | UWB z ours | MILPS xy seed | MILPS xy ours | +smooth | MILPS z seed | MILPS z ours | z_baro ours (UWB / MILPS) | AKF xy seed | AKF xy ours | AKF z seed | AKF z ours | AKF (Q_xx) xy ours | MILPS orientation-free xy |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
for c in "$@"; do
  d=$out/$c
  [ -f "$d/eval/summary.csv" ] || continue
  case $c in t3|t3r) continue;; esac
  read -r su sm suz smz sa saz <<< "$(seedk "$c")"
  echo "| $c | $su | $(val "$d" uwb mqa_xy_m) | $(val "$d" uwb+smooth mqa_xy_m) | $suz | $(val "$d" uwb mqa_z_m) | $sm | $(val "$d" milps mqa_xy_m) | $(val "$d" milps+smooth mqa_xy_m) | $smz | $(val "$d" milps mqa_z_m) | $(val "$d" uwb+baro mqa_z_m) / $(val "$d" milps+baro mqa_z_m) | $sa | $(val "$d" milps/akf-ll mqa_xy_m) | $saz | $(val "$d" milps/akf-ll mqa_z_m) | $(val "$d" milps/akf-xx mqa_xy_m) | $(val "$d" milps-free mqa_xy_m) |"
done
echo
echo "## Route 3: baselines (seed Tables 7.15, 7.16; yaw MQA in degrees, xy in m)"
echo
echo "| campaign | DR yaw seed | DR yaw ours | UWB+baseline yaw seed | UWB+baseline yaw ours | UWB yaw ours | DR xy seed | DR xy ours | UWB+baseline xy seed | ours | reduction of the DR yaw seed / ours |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
for c in t3 t3r; do
  d=$out/$c
  [ -f "$d/eval/summary.csv" ] || continue
  case $c in t3) s="14.29 5.20 4.24 1.50";; t3r) s="10.67 4.75 2.72 2.03";; esac
  read -r sy sb sx sbx <<< "$s"
  dy=$(val "$d" dr mqa_yaw_deg); by=$(val "$d" uwb+baseline mqa_yaw_deg)
  echo "| $c | $sy | $dy | $sb | $by | $(val "$d" uwb mqa_yaw_deg) | $sx | $(val "$d" dr mqa_xy_m) | $sbx | $(val "$d" uwb+baseline mqa_xy_m) | $(awk -v a="$sy" -v b="$sb" 'BEGIN{printf "%.1f", a/b}')× / $(awk -v a="$dy" -v b="$by" 'BEGIN{printf "%.1f", a/b}')× |"
done

echo
echo "## Consistency: NIS per observation of the filtered updates (1 is consistent; 95 % band of the χ² mean)"
echo
echo "| campaign | UWB NIS | UWB band | MILPS NIS | MILPS band | updates rejected whole (UWB / MILPS) |"
echo "| --- | --- | --- | --- | --- | --- |"
# an update whose NIS was used: not rejected, NIS defined
used='$h["rejected"]=="false" && $h["nis"]!="NaN" && $h["nis"]!=""'
# over one diag file, or pooled over several (each with its header)
nis() { awk -F, 'FNR==1{for(i=1;i<=NF;i++)h[$i]=i; next} '"$used"' {s+=$h["nis"]; d+=$h["dof"]} END{if(d>0) printf "%.2f %.3f %.3f", s/d, 1-1.96*sqrt(2/d), 1+1.96*sqrt(2/d); else printf "- - -"}' "$@"; }
rej() { awk -F, 'NR==1{for(i=1;i<=NF;i++)h[$i]=i; next} {n++; if($h["rejected"]=="true") r++} END{printf "%d/%d", r, n}' "$1"; }
for c in "$@"; do
  d=$out/$c/fuse
  [ -f "$d/uwb-diag.csv" ] || continue
  read -r un ul uh <<< "$(nis "$d/uwb-diag.csv")"
  read -r mn ml mh <<< "$(nis "$d/milps-diag.csv")"
  echo "| $c | $un | $ul–$uh | $mn | $ml–$mh | $(rej "$d/uwb-diag.csv") / $(rej "$d/milps-diag.csv") |"
done
# pooled per observation type: the routes 1–2 campaigns, and every campaign
pool() {
  local uf=() mf=() c
  for c in "$@"; do
    [ -f "$out/$c/fuse/uwb-diag.csv" ] && [ -f "$out/$c/fuse/milps-diag.csv" ] || continue
    uf+=("$out/$c/fuse/uwb-diag.csv"); mf+=("$out/$c/fuse/milps-diag.csv")
  done
  [ "${#uf[@]}" -gt 0 ] || return 0
  read -r un ul uh <<< "$(nis "${uf[@]}")"
  read -r mn ml mh <<< "$(nis "${mf[@]}")"
  echo "| pooled: $POOL_NAME | $un | $ul–$uh | $mn | $ml–$mh | |"
}
routes12=()
for c in "$@"; do case $c in t1|t2|t1r|t2r) routes12+=("$c");; esac; done
[ "${#routes12[@]}" -gt 1 ] && POOL_NAME="${routes12[*]}" pool "${routes12[@]}"
[ "$#" -gt "${#routes12[@]}" ] && POOL_NAME="all" pool "$@"

echo
echo "Split by the observations' own share of Q_vv (diag column obs_share; ≥ 0.9: the σ of the"
echo "observations is tested, < 0.9: the prior's covariance is), NIS per observation (updates):"
echo
echo "| campaign | UWB ≥ 0.9 | UWB < 0.9 | MILPS ≥ 0.9 | MILPS < 0.9 |"
echo "| --- | --- | --- | --- | --- |"
nis_share() { awk -F, -v hi="$2" 'NR==1{for(i=1;i<=NF;i++)h[$i]=i; next} '"$used"' && (($h["obs_share"]>=0.9)==hi) {s+=$h["nis"]; d+=$h["dof"]; n++} END{if(d>0) printf "%.2f (%d)", s/d, n; else printf "-"}' "$1"; }
for c in "$@"; do
  d=$out/$c/fuse
  [ -f "$d/uwb-diag.csv" ] || continue
  echo "| $c | $(nis_share "$d/uwb-diag.csv" 1) | $(nis_share "$d/uwb-diag.csv" 0) | $(nis_share "$d/milps-diag.csv" 1) | $(nis_share "$d/milps-diag.csv" 0) |"
done

echo
echo "The readings alone, at the true state (evaluate's eval/readings.csv: residual over the σ fuse"
echo "gives it, mean z² within 4σ and its band): the readings' share of any filter's NIS on them —"
echo "where they dominate Q_vv, a consistent filter's NIS follows these figures. MILPS far: |b| < 10 mGs"
echo "against the field at the flip, near: against the slot model at the true state:"
echo
echo "| campaign | UWB z² | UWB band | MILPS far z² | MILPS far band | MILPS near z² | gross UWB readings (> 4σ) |"
echo "| --- | --- | --- | --- | --- | --- | --- |"
# stream,component → "mean lo hi n_beyond"
rd() { awk -F, -v s="$2" -v c="$3" 'NR==1{for(i=1;i<=NF;i++)h[$i]=i; next} $h["stream"]==s && $h["component"]==c {printf "%.2f %.3f %.3f %d", $h["mean_z2"], $h["band_lo"], $h["band_hi"], $h["n_beyond"]; f=1} END{if(!f) printf "- - - -"}' "$1"; }
for c in "$@"; do
  r=$out/$c/eval/readings.csv
  [ -f "$r" ] || continue
  read -r uz ul uh ub <<< "$(rd "$r" uwb all)"
  read -r mz ml mh _ <<< "$(rd "$r" milps far_all)"
  read -r nz _ _ _ <<< "$(rd "$r" milps near_slot_all)"
  echo "| $c | $uz | $ul–$uh | $mz | $ml–$mh | $nz | $ub |"
done

echo
echo "## Runs skipped (a stream missing)"
echo
n=0
for c in "$@"; do
  for f in "$out/$c"/fuse/*.done "$out/$c"/milps/*.done "$out/$c"/baselines/*.done; do
    [ -f "$f" ] || continue
    if grep -q '^skipped' "$f"; then
      echo "- $c $(basename "$f" .done): $(sed 's/^skipped: //' "$f")"; n=$((n + 1))
    fi
  done
done
[ "$n" -eq 0 ] && echo "None: every campaign has every stream."
true

echo
echo "## Plots"
echo
for c in "$@"; do
  [ -f "$out/$c/eval/floorplan.png" ] && echo "- $c: [floor plan with the tracks]($c/eval/floorplan.png), [per-point deviations xy]($c/eval/points_xy.png), [z]($c/eval/points_z.png), [error over time]($c/eval/error_time.png)"
done
if [ -f "$out/allan/static-adev.png" ]; then
  echo
  echo "## Allan curves of a simulated static log (configs/campaigns/static.toml, 1780 s at rest; seed Fig. 3.20)"
  echo
  echo "![overlapping Allan deviation](allan/static-adev.png)"
  echo
  echo "Simulated: white noise 0.16 °/s and 0.015 m/s² rms at 200 Hz (Table 3.2), i.e. N = 1.97·10⁻⁴ rad/s·√s and"
  echo "1.06·10⁻³ m/s²·√s, plus a first-order Gauss–Markov bias instability (docs/campaign-config.md)."
  echo
  echo "| channel | coefficient | value | unit | read at τ (s) |"
  echo "| --- | --- | --- | --- | --- |"
  awk -F, 'NR==1{for(i=1;i<=NF;i++)h[$i]=i; next} $h["coefficient"] ~ /^(random_walk_N|bias_instability_B|rate_random_walk_K)$/ {v = ($h["identifiable"]=="true") ? sprintf("%.3e", $h["value"]) : "not identifiable"; printf "| %s | %s | %s | %s | %s |\n", $h["channel"], $h["coefficient"], v, $h["unit"], $h["tau_s"]}' "$out/allan/static-coeffs.csv" 2>/dev/null || true
fi
true
