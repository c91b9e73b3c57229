use proptest::prelude::*;

use super::*;
use crate::pipeline::{shard_range, ShardSpec};

/// A track of `len` frames from `first`, a 20 × 20 box in lane `lane` (50 px apart, so that
/// no two lanes' boxes overlap) moving 1 px per frame to the right.
fn track(id: u64, lane: usize, first: usize, len: usize) -> Track {
    Track {
        id,
        states: (first..first + len)
            .map(|f| TrackState {
                frame: f,
                bbox: BBox::new(f as f64, 50.0 * lane as f64, 20.0, 20.0),
                position: (f as f64 + 10.0, 50.0 * lane as f64 + 10.0),
                velocity: (1.0, 0.0),
                matched: true,
                measurement: None,
            })
            .collect(),
    }
}

/// What shard `range` of a run whose tracks are `truth` sees: each track's states in the
/// frames it reads, boxes moved by `jitter` px in the frames it does not own (a shard's
/// estimate near its ends differs from the single run's), identifiers of its own (numbered
/// from 100 in reverse order, so that nothing can rely on them).
fn seen_by(range: &ShardRange, truth: &[Track], jitter: f64) -> ShardTracks {
    let mut tracks: Vec<Track> = truth
        .iter()
        .filter_map(|t| {
            let states: Vec<TrackState> = t
                .states
                .iter()
                .filter(|s| range.read.contains(&s.frame))
                .cloned()
                .map(|mut s| {
                    if !range.owns(s.frame) {
                        s.bbox.left += jitter;
                        s.bbox.top -= jitter;
                    }
                    s
                })
                .collect();
            (!states.is_empty()).then_some(Track { id: 0, states })
        })
        .collect();
    tracks.reverse();
    for (k, t) in tracks.iter_mut().enumerate() {
        t.id = 100 + k as u64;
    }
    ShardTracks {
        range: range.clone(),
        tracks,
    }
}

fn shards(total: usize, n: usize, overlap: usize, truth: &[Track], jitter: f64) -> Vec<ShardTracks> {
    (0..n)
        .map(|i| {
            seen_by(
                &shard_range(total, ShardSpec::new(i, n).unwrap(), overlap).unwrap(),
                truth,
                jitter,
            )
        })
        .collect()
}

/// `tracks` numbered as the merge numbers them (the order a single run confirms them).
fn numbered(mut tracks: Vec<Track>, confirm_hits: usize) -> Vec<Track> {
    tracks.sort_by_key(|t| {
        let c = t.states[(confirm_hits - 1).min(t.states.len() - 1)].frame;
        (c, t.states[0].frame, t.states[0].bbox.top as i64)
    });
    for (k, t) in tracks.iter_mut().enumerate() {
        t.id = k as u64 + 1;
    }
    tracks
}

#[test]
fn a_track_crossing_seams_keeps_one_identifier() {
    // 120 frames in 3 shards (seams at 40 and 80), overlap 8. Track A runs through both seams,
    // B crosses the second only, C lies inside the first shard.
    let truth = numbered(vec![track(0, 0, 5, 110), track(0, 1, 60, 40), track(0, 2, 10, 20)], 3);
    let merged = merge_tracks(&shards(120, 3, 8, &truth, 1.5), &MergeParams::default()).unwrap();
    // Exactly the single run's tracks, identifiers included: each frame's state comes from the
    // shard that owns it, where the shard's boxes are the single run's (the jitter lies in the
    // frames it does not own).
    assert_eq!(merged.tracks, truth);
    assert_eq!(merged.seams.len(), 2);
    assert_eq!((merged.seams[0].frame, merged.seams[0].shared.clone()), (40, 32..48));
    assert_eq!((merged.seams[0].joined, merged.seams[1].joined), (1, 2));
    // The joined pairs differ by the jitter in the neighbour's frames: 1.5 px.
    assert_eq!(merged.seams[1].max_box_diff, Some(1.5));
    let agree = agreement(&merged.tracks, &truth, &[32..48, 72..88], 0.5);
    assert!(agree.same_tracks() && agree.same_ids == 3, "{agree:?}");
}

#[test]
fn a_track_ending_inside_an_overlap_is_not_duplicated() {
    // Seam at 50, shared frames 40..60. One track ends at frame 44 (in the left shard's own
    // frames), one at 55 (in the right's), one starts at 45 (in the left's): each is seen by
    // both shards and must come out once, with its own frames.
    let truth = numbered(vec![track(0, 0, 20, 25), track(0, 1, 30, 26), track(0, 2, 45, 40)], 3);
    let s = shards(100, 2, 10, &truth, 0.0);
    assert_eq!((s[0].tracks.len(), s[1].tracks.len()), (3, 3));
    let merged = merge_tracks(&s, &MergeParams::default()).unwrap();
    assert_eq!(merged.tracks.len(), 3);
    assert_eq!(merged.tracks, truth);
    assert_eq!(merged.seams[0].joined, 3);
    // A track that only the right shard saw, in the left shard's frames (a warm-up false
    // alarm), is not the left shard's to report: it is dropped. One that runs on into the right
    // shard's own frames keeps those only.
    let mut s = s;
    s[1].tracks.push(track(7, 4, 41, 5));
    s[1].tracks.push(track(8, 5, 41, 15));
    let merged = merge_tracks(&s, &MergeParams::default()).unwrap();
    assert_eq!(merged.tracks.len(), 4);
    let extra = merged.tracks.iter().find(|t| t.states[0].bbox.top == 250.0).unwrap();
    assert_eq!(extra.states.first().unwrap().frame, 50);
    assert_eq!(extra.states.last().unwrap().frame, 55);
}

#[test]
fn two_objects_are_not_joined() {
    // Left: an object in lane 0 until the seam; right: another in lane 1 from the seam on. No
    // common box: two tracks.
    let left = track(1, 0, 0, 55);
    let right = track(1, 1, 45, 55);
    let r0 = shard_range(100, ShardSpec::new(0, 2).unwrap(), 10).unwrap();
    let r1 = shard_range(100, ShardSpec::new(1, 2).unwrap(), 10).unwrap();
    let merged = merge_tracks(
        &[
            ShardTracks {
                range: r0,
                tracks: vec![left],
            },
            ShardTracks {
                range: r1,
                tracks: vec![right],
            },
        ],
        &MergeParams::default(),
    )
    .unwrap();
    assert_eq!(merged.tracks.len(), 2);
    assert_eq!(merged.seams[0].joined, 0);
    assert_eq!(merged.seams[0].mean_iou, None);
    assert_eq!(merged.tracks[0].states.last().unwrap().frame, 49);
    assert_eq!(merged.tracks[1].states[0].frame, 50);
}

#[test]
fn sets_of_shards_that_are_not_one_split_are_refused() {
    let truth = vec![track(1, 0, 0, 60)];
    let s = shards(60, 3, 4, &truth, 0.0);
    let p = MergeParams::default();
    assert_eq!(merge_tracks(&[], &p), Err(Error::NoShards));
    let e = merge_tracks(&[s[0].clone(), s[2].clone()], &p).unwrap_err();
    assert_eq!(
        e.to_string(),
        "shard(s) [1] of 3 are missing (shards are numbered 0 to 2)"
    );
    let e = merge_tracks(&[s[0].clone(), s[1].clone(), s[1].clone()], &p).unwrap_err();
    assert_eq!(e, Error::Duplicate { index: 1, count: 3 });
    let other = shards(61, 3, 4, &truth, 0.0);
    let e = merge_tracks(&[s[0].clone(), other[1].clone(), s[2].clone()], &p).unwrap_err();
    assert!(e.to_string().contains("the number of frames is 61"), "{e}");
    let four = shards(60, 4, 4, &truth, 0.0);
    assert!(matches!(
        merge_tracks(&[s[0].clone(), four[1].clone(), s[2].clone()], &p),
        Err(Error::Mismatch { .. })
    ));
    let mut gap = s.clone();
    gap[1].range.own = 21..40;
    assert!(matches!(merge_tracks(&gap, &p), Err(Error::NotTiling { index: 1, .. })));
    let bad = MergeParams {
        min_iou: 0.0,
        ..MergeParams::default()
    };
    assert!(merge_tracks(&s, &bad).unwrap_err().to_string().contains("min_iou = 0"));
}

#[test]
fn agreement_counts_differences_at_and_away_from_seams() {
    let a = vec![track(1, 0, 0, 30), track(2, 1, 0, 30)];
    let mut b = a.clone();
    b[0].states[5].bbox.left += 0.5; // away from the seam
    b[0].states[12].bbox.top += 2.0; // at the seam (10..14)
    b[1].id = 3;
    b[1].states.pop();
    let seam = 10..14;
    let g = agreement(&a, &b, std::slice::from_ref(&seam), 0.5);
    assert_eq!((g.paired, g.same_ids, g.frames_differ), (2, 1, 1));
    assert_eq!((g.max_box_diff_outside, g.max_box_diff_at_seams), (0.5, 2.0));
    assert_eq!(g.frames_over_1px, 1);
    assert_eq!(g.frames_at_seams + g.frames_outside_seams, 59);
    assert!(!g.same_tracks());
    assert!(agreement(&a, &a, &[], 0.5).same_tracks());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Any tracks (one per lane, so that objects never overlap), any number of shards and any
    /// overlap ≥ 1, shards given in any order: the merge gives back the single run's tracks
    /// exactly, whatever the shards saw in the frames they do not own (jitter up to 3 px on
    /// 20 px boxes keeps the IoU of one object's two views above 0.5: (17/23)² ≈ 0.55).
    #[test]
    fn merging_what_shards_saw_gives_the_single_run(
        total in 20usize..160,
        n in 1usize..6,
        overlap in 1usize..12,
        spans in prop::collection::vec((0.0f64..1.0, 0.0f64..1.0), 0..6),
        jitter in 0.0f64..3.0,
        rotate in 0usize..6,
    ) {
        let truth: Vec<Track> = spans
            .iter()
            .enumerate()
            .map(|(lane, &(a, l))| {
                let first = (a * (total - 1) as f64) as usize;
                let len = 1 + (l * (total - first - 1) as f64) as usize;
                track(0, lane, first, len)
            })
            .collect();
        let truth = numbered(truth, 3);
        let mut s = shards(total, n, overlap, &truth, jitter);
        s.rotate_left(rotate % n);
        s.reverse();
        let merged = merge_tracks(&s, &MergeParams::default()).unwrap();
        prop_assert_eq!(&merged.tracks, &truth);
        let order: Vec<usize> = merged.order.iter().map(|&p| s[p].range.spec.index).collect();
        prop_assert_eq!(order, (0..n).collect::<Vec<_>>());
    }
}
