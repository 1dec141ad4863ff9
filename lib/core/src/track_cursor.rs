//! A track read at increasing times while its samples arrive a batch at a time: what
//! [`Track::at`] gives on the whole track, bit for bit, with only the samples from the last
//! query's lower neighbour on in memory (a 10-hour truth or track is never whole).

use crate::eval::{AtError, Pose, Track};
use std::collections::VecDeque;

/// Where a cursor's samples come from: the next batch of samples, in time order; `None` at
/// the end (a source that fails ends early and keeps its error for its owner to report).
pub trait TrackSource {
    /// The next batch.
    fn next_batch(&mut self) -> Option<Track>;
}

/// How many samples before the lower neighbour may stay before they are dropped.
const SLACK: usize = 1 << 16;

/// See the module doc.
pub struct TrackCursor<S> {
    source: S,
    /// samples base.. of the track
    buf: Track,
    base: usize,
    /// the last query's lower neighbour in the buffer (the next search starts there)
    last: usize,
    ended: bool,
    /// the track's first time (for the errors' span)
    first: Option<f64>,
}

impl<S: TrackSource> TrackCursor<S> {
    /// A cursor at the track's start.
    pub fn new(source: S) -> Self {
        TrackCursor {
            source,
            buf: Track::default(),
            base: 0,
            last: 0,
            ended: false,
            first: None,
        }
    }

    /// The source (to ask it for its error, or how much it read).
    pub fn source(&self) -> &S {
        &self.source
    }

    /// The source, the cursor done with.
    pub fn into_source(self) -> S {
        self.source
    }

    /// The source, to hand it more (a [`Fed`] cursor).
    fn source_mut(&mut self) -> &mut S {
        &mut self.source
    }

    /// [`Track::at`] at `t`; the times asked for must not decrease. (An `Outside` error's span
    /// ends at the last sample read so far: a time before the start reads no further.)
    pub fn at(&mut self, t: f64) -> Pose {
        // a sample after t, or the end: the two neighbours are then in the buffer
        while !self.ended && self.buf.t.last().is_none_or(|&l| l <= t) {
            match self.source.next_batch() {
                Some(b) => self.append(b),
                None => self.ended = true,
            }
        }
        let (i0, i1) = (self.buf.neighbours_after(t, self.last)).map_err(|e| self.global(e))?;
        let got = self.buf.between(i0, i1, t).map_err(|e| self.global(e));
        self.last = i0;
        self.drop_before(i0);
        got
    }

    /// An error of the buffer as the whole track gives it: rows from the track's start, the
    /// span from its first time.
    fn global(&self, e: AtError) -> AtError {
        match e {
            AtError::Outside { t, t1, .. } => AtError::Outside {
                t,
                t0: self.first.unwrap_or(f64::NAN),
                t1,
            },
            AtError::NaN { t, row } => AtError::NaN {
                t,
                row: row + self.base,
            },
        }
    }

    fn append(&mut self, b: Track) {
        self.first = self.first.or(b.t.first().copied());
        self.buf.append(b);
    }

    /// Forget the samples before buffer index `i` (once enough have gathered).
    fn drop_before(&mut self, i: usize) {
        if i > SLACK {
            self.buf.t.drain(..i);
            self.buf.pos.drain(..i);
            if let Some(q) = &mut self.buf.q {
                q.drain(..i);
            }
            self.base += i;
            self.last -= i;
        }
    }
}

/// [`TrackCursor`]'s answers over a track held whole, read where it lies: no batch of it is
/// copied (a campaign's truth, kept once, is read by every track's evaluation).
pub struct InPlace<'a> {
    track: &'a Track,
    /// the last query's lower neighbour (the next search starts there)
    last: usize,
}

impl<'a> InPlace<'a> {
    /// A cursor at the track's start.
    pub fn new(track: &'a Track) -> Self {
        InPlace { track, last: 0 }
    }

    /// [`Track::at`] at `t`, the search started at the last query's neighbour; the times asked
    /// for must not decrease.
    pub fn at(&mut self, t: f64) -> Pose {
        let (i0, i1) = self.track.neighbours_after(t, self.last)?;
        self.last = i0;
        self.track.between(i0, i1, t)
    }
}

/// The batches handed to a [`Fed`] cursor that it has not read yet.
#[derive(Default)]
struct Queue(VecDeque<Track>);

impl TrackSource for Queue {
    fn next_batch(&mut self) -> Option<Track> {
        self.0.pop_front()
    }
}

/// A track read at times known beforehand while a pass that reads it for something else hands
/// it its batches: the answers of a [`TrackCursor`] over the same batches, bit for bit (errors
/// too), without reading the track a second time. A time is answered once a batch after it has
/// come (never sooner, so the cursor never takes the queue's end for the track's); it holds no
/// more than that cursor does when it answers the next time, and nothing once every time is
/// answered.
pub struct Fed {
    cursor: TrackCursor<Queue>,
    /// the times, non-decreasing (`None`: not asked)
    times: Vec<Option<f64>>,
    out: Vec<Option<Pose>>,
}

impl Fed {
    /// A cursor for `times` (non-decreasing; `None` entries are skipped).
    pub fn new(times: &[Option<f64>]) -> Self {
        let mut fed = Fed {
            cursor: TrackCursor::new(Queue::default()),
            times: times.to_vec(),
            out: Vec::with_capacity(times.len()),
        };
        // the times not asked before the first asked one: none of them waits for a batch
        fed.answer_while(|_| false);
        fed
    }

    /// The track's next batch: every time before its last sample is answered.
    pub fn feed(&mut self, batch: &Track) {
        if self.out.len() == self.times.len() {
            return;
        }
        let Some(&last) = batch.t.last() else {
            return;
        };
        self.cursor.source_mut().0.push_back(batch.clone());
        // a NaN time reads no batch, so it is answered in its turn
        self.answer_while(|t| t < last || t.is_nan());
    }

    /// The track has ended: the answers at every time.
    pub fn finish(mut self) -> Vec<Option<Pose>> {
        self.answer_while(|_| true);
        self.out
    }

    fn answer_while(&mut self, ready: impl Fn(f64) -> bool) {
        while let Some(&next) = self.times.get(self.out.len()) {
            match next {
                None => self.out.push(None),
                Some(t) if ready(t) => self.out.push(Some(self.cursor.at(t))),
                Some(_) => break,
            }
        }
    }
}

/// A pose at a time, as a track or the truth gives it ([`Track::at`]).
pub trait PoseAt {
    /// Position (and orientation) at `t`.
    fn pose_at(&self, t: f64) -> Pose;
}

impl PoseAt for Track {
    fn pose_at(&self, t: f64) -> Pose {
        self.at(t)
    }
}

/// A track read at a set of times known beforehand, in one pass of a cursor: answers
/// [`PoseAt`] at exactly those times (any other is `Outside`).
pub struct Sampled {
    t: Vec<f64>,
    at: Vec<Pose>,
}

impl Sampled {
    /// The cursor's track at `times` (any order, repeats allowed).
    pub fn read<S: TrackSource>(mut times: Vec<f64>, cursor: &mut TrackCursor<S>) -> Self {
        times.retain(|t| !t.is_nan());
        times.sort_by(f64::total_cmp);
        times.dedup();
        let at = times.iter().map(|&t| cursor.at(t)).collect();
        Sampled { t: times, at }
    }
}

impl PoseAt for Sampled {
    fn pose_at(&self, t: f64) -> Pose {
        match self.t.binary_search_by(|x| x.total_cmp(&t)) {
            Ok(i) => self.at[i],
            Err(_) => Err(AtError::Outside {
                t,
                t0: f64::NAN,
                t1: f64::NAN,
            }),
        }
    }
}

/// A whole track given out in batches of `size` samples (tests, and tracks already in memory).
pub struct Batches<'a> {
    track: &'a Track,
    size: usize,
    next: usize,
}

impl<'a> Batches<'a> {
    /// `track` in batches of `size` samples.
    pub fn new(track: &'a Track, size: usize) -> Self {
        Batches {
            track,
            size: size.max(1),
            next: 0,
        }
    }
}

impl TrackSource for Batches<'_> {
    fn next_batch(&mut self) -> Option<Track> {
        let (a, n) = (self.next, self.track.t.len());
        if a >= n {
            return None;
        }
        let b = (a + self.size).min(n);
        self.next = b;
        Some(Track {
            t: self.track.t[a..b].to_vec(),
            pos: self.track.pos[a..b].to_vec(),
            q: self.track.q.as_ref().map(|q| q[a..b].to_vec()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::Quat;
    use nalgebra::{Vector3, Vector4};

    /// 200 000 samples 5 ms apart (a gap of 1 s in the middle) with NaN rows here and there.
    fn track() -> Track {
        let n = 200_000;
        let mut t: Vec<f64> = (0..n).map(|i| i as f64 * 0.005).collect();
        for x in t.iter_mut().skip(n / 2) {
            *x += 1.0;
        }
        let mut pos: Vec<Vector3<f64>> = t
            .iter()
            .map(|&x| Vector3::new(x.sin(), (0.3 * x).cos(), 0.01 * x))
            .collect();
        let q: Vec<Quat> = t
            .iter()
            .map(|&x| Vector4::new((0.1 * x).cos(), 0.0, 0.0, (0.1 * x).sin()))
            .collect();
        for k in [17, 70_000, 131_072, 199_999] {
            pos[k][1] = f64::NAN;
        }
        Track { t, pos, q: Some(q) }
    }

    #[test]
    fn a_sampled_track_answers_at_its_times_what_the_track_does() {
        let whole = track();
        let times = vec![3.2, -1.0, 0.085, 3.2, 512.0, 0.0];
        let s = Sampled::read(
            times.clone(),
            &mut TrackCursor::new(Batches::new(&whole, 1000)),
        );
        for t in times {
            assert_eq!(s.pose_at(t).ok(), whole.at(t).ok(), "t = {t}");
        }
        assert!(matches!(s.pose_at(1.5), Err(AtError::Outside { .. })));
    }

    #[test]
    fn the_cursor_reads_what_the_whole_track_gives_bit_for_bit() {
        let whole = track();
        let (t0, t1) = (whole.t[0], whole.t[whole.t.len() - 1]);
        // before the start, on samples, between them, in the gap, at and after the end, repeated
        let mut times: Vec<f64> = vec![t0 - 1.0, t0, t0];
        times.extend((0..300_000).map(|k| k as f64 * 0.00347 + 0.0001));
        times.extend(whole.t.iter().step_by(997).copied());
        times.extend([t1, t1, t1 + 0.5]);
        times.sort_by(f64::total_cmp);
        for size in [1, 3, 4096, 65_537, 200_000] {
            let mut c = TrackCursor::new(Batches::new(&whole, size));
            for &t in &times {
                let (a, b) = (c.at(t), whole.at(t));
                // an Outside error's span is the samples read so far (the end is not read
                // for a time before the start): compared by kind
                let bits = |r: &Pose| match r {
                    Ok((p, q)) => Ok((p.map(f64::to_bits), q.map(|q| q.map(f64::to_bits)))),
                    Err(AtError::Outside { t, .. }) => Err((*t, None)),
                    Err(AtError::NaN { t, row }) => Err((*t, Some(*row))),
                };
                assert_eq!(bits(&a), bits(&b), "t = {t}, batches of {size}");
            }
        }
        // fed a batch at a time: every answer the cursor's over the same batches, its errors too
        let mut asked: Vec<Option<f64>> = times.iter().map(|&t| Some(t)).collect();
        asked.insert(5, None);
        asked.insert(9, Some(f64::NAN));
        for size in [1, 4096, 65_537, 200_000] {
            let mut c = TrackCursor::new(Batches::new(&whole, size));
            let want: Vec<String> = (asked.iter())
                .map(|t| format!("{:?}", t.map(|t| c.at(t))))
                .collect();
            let mut fed = Fed::new(&asked);
            let mut batches = Batches::new(&whole, size);
            while let Some(b) = batches.next_batch() {
                fed.feed(&b);
            }
            let got: Vec<String> = fed.finish().iter().map(|p| format!("{p:?}")).collect();
            assert_eq!(got, want, "batches of {size}");
        }
        // nothing asked: no batch is held
        let mut none = Fed::new(&[None, None]);
        none.feed(&Batches::new(&whole, 4096).next_batch().unwrap());
        assert!(none.cursor.source_mut().0.is_empty());
        assert_eq!(none.finish(), vec![None, None]);
        // in place: every answer Track::at's, its errors too
        let mut c = InPlace::new(&whole);
        for &t in &times {
            assert_eq!(
                format!("{:?}", c.at(t)),
                format!("{:?}", whole.at(t)),
                "t = {t}, in place"
            );
        }
    }
}
