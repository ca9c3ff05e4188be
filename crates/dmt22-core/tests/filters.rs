//! Property tests of the filter chain against an obvious per-event implementation of its table
//! (docs/design.md, Filters), and the invariances the chain promises (chunking, threads, counts add up).

use dmt22_core::Events;
use dmt22_core::filters::{Columns, FilterChain, FilterConfig, HotPixelRule, apply, keep_mask};
use proptest::prelude::*;

/// The obvious version: a map from cell to its last event, every rule written out as in the table.
fn reference(x: &[u16], y: &[u16], t: &[i64], p: &[bool], w: u32, h: u32, c: &FilterConfig) -> Vec<bool> {
    let s = c.subsample as i64;
    let (cw, ch) = ((w as i64 + s - 1) / s, (h as i64 + s - 1) / s);
    let mut last: std::collections::HashMap<(i64, i64), (i64, u16, u16)> = Default::default();
    let mut last_pol: std::collections::HashMap<(i64, i64, bool), i64> = Default::default();
    let mut out = Vec::new();
    for i in 0..x.len() {
        let (cx, cy) = (x[i] as i64 / s, y[i] as i64 / s);
        let prev = last.get(&(cx, cy)).copied();
        let mut removed = false;
        if c.first_event && prev.is_none() {
            removed = true;
        }
        if c.background_activity && prev.is_none_or(|(pt, _, _)| t[i] - pt >= c.dt_ba_us) {
            removed = true;
        }
        if c.hot_pixel
            && let Some((_, px, py)) = prev
        {
            let hot = match c.hot_pixel_rule {
                HotPixelRule::SamePixel => px == x[i] && py == y[i],
                HotPixelRule::PaperLiteral => px == x[i] || py == y[i],
            };
            removed |= hot;
        }
        if c.refractory && prev.is_some_and(|(pt, _, _)| t[i] - pt <= c.dt_refr_us) {
            removed = true;
        }
        if c.polarity {
            let mut support = false;
            for nx in cx - 1..=cx + 1 {
                for ny in cy - 1..=cy + 1 {
                    if nx < 0 || ny < 0 || nx >= cw || ny >= ch {
                        continue;
                    }
                    if let Some(&pt) = last_pol.get(&(nx, ny, !p[i])) {
                        support |= t[i] - pt <= c.dt_pol_us;
                    }
                }
            }
            removed |= !support;
        }
        last.insert((cx, cy), (t[i], x[i], y[i]));
        last_pol.insert((cx, cy, p[i]), t[i]);
        out.push(!removed);
    }
    out
}

#[derive(Debug, Clone)]
struct Stream {
    x: Vec<u16>,
    y: Vec<u16>,
    t: Vec<i64>,
    p: Vec<bool>,
}

/// Small sensors and few pixels so cells repeat, pixels repeat (hot pixels) and times tie.
fn stream(max_len: usize) -> impl Strategy<Value = Stream> {
    prop::collection::vec((0u16..20, 0u16..12, 0i64..40, any::<bool>()), 0..max_len).prop_map(|v| {
        let mut t = 0;
        let mut s = Stream { x: vec![], y: vec![], t: vec![], p: vec![] };
        for (x, y, dt, p) in v {
            t += if dt > 30 { dt * 50 } else { dt % 4 }; // bursts of equal times and long gaps
            s.x.push(x);
            s.y.push(y);
            s.t.push(t);
            s.p.push(p);
        }
        s
    })
}

fn config() -> impl Strategy<Value = FilterConfig> {
    (0u32..4, any::<[bool; 5]>(), any::<bool>(), 0i64..200, 0i64..20, 0i64..300, prop::option::of(1i64..500))
        .prop_map(|(n, on, literal, ba, refr, pol, packet)| FilterConfig {
            subsample: 1 << n,
            dt_ba_us: ba,
            dt_refr_us: refr,
            dt_pol_us: pol,
            first_event: on[0],
            background_activity: on[1],
            hot_pixel: on[2],
            refractory: on[3],
            polarity: on[4],
            hot_pixel_rule: if literal { HotPixelRule::PaperLiteral } else { HotPixelRule::SamePixel },
            step_us: packet,
        })
}

const W: u32 = 20;
const H: u32 = 12;

proptest! {
    #[test]
    fn mask_equals_reference(s in stream(300), c in config()) {
        let ev = Events::new(&s.x, &s.y, &s.t, &s.p, W, H).unwrap();
        let mask = keep_mask(ev, c.clone(), 1).unwrap();
        prop_assert_eq!(&mask, &reference(&s.x, &s.y, &s.t, &s.p, W, H, &c));
        let kept = apply(ev, c, 1).unwrap();
        let idx: Vec<usize> = (0..mask.len()).filter(|&i| mask[i]).collect();
        prop_assert_eq!(kept.t, idx.iter().map(|&i| s.t[i]).collect::<Vec<_>>());
        prop_assert_eq!(kept.x, idx.iter().map(|&i| s.x[i]).collect::<Vec<_>>());
    }

    #[test]
    fn any_chunking_gives_the_same_result(s in stream(300), c in config(), cuts in prop::collection::vec(0usize..300, 0..6)) {
        let ev = Events::new(&s.x, &s.y, &s.t, &s.p, W, H).unwrap();
        let mut whole = FilterChain::new(W, H, c.clone()).unwrap();
        let mask = whole.push_mask(ev, 1).unwrap();
        let mut cuts: Vec<usize> = cuts.into_iter().map(|k| k.min(s.x.len())).collect();
        cuts.push(0);
        cuts.push(s.x.len());
        cuts.sort_unstable();
        let mut chunked = FilterChain::new(W, H, c.clone()).unwrap();
        let mut pieces = Vec::new();
        for w in cuts.windows(2) {
            pieces.extend(chunked.push_mask(ev.slice(w[0], w[1]), 1).unwrap());
        }
        prop_assert_eq!(pieces, mask);
        if c.step_us.is_some() {
            prop_assert_eq!(chunked.stats(), whole.stats());
        } else {
            prop_assert_eq!(chunked.stats().total, whole.stats().total);
        }
    }

    #[test]
    fn threaded_split_equals_reference(s in stream(300), c in config(), threads in 2usize..5, stats in any::<bool>()) {
        // The split threshold lowered to one event, so these small streams take the threaded
        // path (pieces, fix-ups, moved runs) and meet the reference event by event.
        let ev = Events::new(&s.x, &s.y, &s.t, &s.p, W, H).unwrap();
        let expected = reference(&s.x, &s.y, &s.t, &s.p, W, H, &c);
        let chain = |c: &FilterConfig| {
            let mut chain = FilterChain::new(W, H, c.clone()).unwrap();
            chain.set_min_events_per_thread(1);
            if stats { chain } else { chain.without_stats() }
        };
        let mut one = FilterChain::new(W, H, c.clone()).unwrap();
        let single = one.push_mask(ev, 1).unwrap();
        let mut split = chain(&c);
        prop_assert_eq!(split.threads_for(s.x.len(), threads), if c.polarity { 1 } else { threads.min(s.x.len()).max(1) });
        prop_assert_eq!(&split.push_mask(ev, threads).unwrap(), &expected);
        if stats && c.step_us.is_some() {
            prop_assert_eq!(split.stats(), one.stats());
        } else if stats {
            prop_assert_eq!(split.stats().total, one.stats().total);
        }
        let kept = chain(&c).push(ev, threads).unwrap();
        let idx: Vec<usize> = (0..single.len()).filter(|&i| single[i]).collect();
        prop_assert_eq!(&single, &expected);
        prop_assert_eq!(kept.t, idx.iter().map(|&i| s.t[i]).collect::<Vec<_>>());
        prop_assert_eq!(kept.x, idx.iter().map(|&i| s.x[i]).collect::<Vec<_>>());
        prop_assert_eq!(kept.y, idx.iter().map(|&i| s.y[i]).collect::<Vec<_>>());
        prop_assert_eq!(kept.p, idx.iter().map(|&i| s.p[i]).collect::<Vec<_>>());
    }

    #[test]
    fn counts_add_up(s in stream(300), c in config()) {
        let ev = Events::new(&s.x, &s.y, &s.t, &s.p, W, H).unwrap();
        let mut chain = FilterChain::new(W, H, c).unwrap();
        let mask = chain.push_mask(ev, 1).unwrap();
        let st = chain.stats();
        prop_assert_eq!(st.total.events_in as usize, s.x.len());
        prop_assert_eq!(st.total.events_kept as usize, mask.iter().filter(|&&m| m).count());
        prop_assert_eq!(st.total.events_kept + st.total.first_removed.iter().sum::<u64>(), st.total.events_in);
        let packet_in: u64 = st.packets.iter().map(|q| q.counts.events_in).sum();
        prop_assert_eq!(packet_in, st.total.events_in);
    }
}

/// A long random stream with hot pixels, for the thread split.
fn long_stream(n: usize, seed: u64) -> Stream {
    let mut state = seed;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut s = Stream { x: vec![], y: vec![], t: vec![], p: vec![] };
    let mut t = 0i64;
    for _ in 0..n {
        let r = next();
        t += (r % 3) as i64;
        let hot = r % 10 == 0;
        s.x.push(if hot { 7 } else { ((r >> 8) % 240) as u16 });
        s.y.push(if hot { 9 } else { ((r >> 20) % 180) as u16 });
        s.t.push(t);
        s.p.push((r >> 40) & 1 == 1);
    }
    s
}

#[test]
fn threads_give_the_same_result_and_stats() {
    let s = long_stream(2_800_000, 42);
    for rule in [HotPixelRule::SamePixel, HotPixelRule::PaperLiteral] {
        for (subsample, step_us) in [(1, Some(30_000)), (4, Some(777)), (8, None)] {
            let c = FilterConfig { subsample, hot_pixel_rule: rule, step_us, ..Default::default() };
            let ev = Events::new(&s.x, &s.y, &s.t, &s.p, 240, 180).unwrap();
            let mut one = FilterChain::new(240, 180, c.clone()).unwrap();
            let mut many = FilterChain::new(240, 180, c.clone()).unwrap();
            // two calls each, so the threaded call also starts from a non-blank state
            let (a, b) = (ev.slice(0, 1_200_000), ev.slice(1_200_000, s.x.len()));
            let mut m1 = one.push_mask(a, 1).unwrap();
            m1.extend(one.push_mask(b, 1).unwrap());
            let mut m4 = many.push_mask(a, 4).unwrap();
            m4.extend(many.push_mask(b, 4).unwrap());
            assert_eq!(many.threads_for(b.len(), 4), 3);
            assert_eq!(m1, m4, "mask, s = {subsample}, {rule}");
            assert_eq!(one.stats(), many.stats(), "stats, s = {subsample}, {rule}");
            let k1 = apply(ev, c.clone(), 1).unwrap();
            let k3 = apply(ev, c.clone(), 3).unwrap();
            assert_eq!(k1, k3);
            assert_eq!(k1.len(), m1.iter().filter(|&&m| m).count());
            // small calls (validated whole first) agree with the large ones (validated in blocks)
            let mut small = FilterChain::new(240, 180, c.clone()).unwrap();
            let mut ms = Vec::new();
            for start in (0..s.x.len()).step_by(50_000) {
                ms.extend(small.push_mask(ev.slice(start, (start + 50_000).min(s.x.len())), 1).unwrap());
            }
            assert_eq!(ms, m1);
        }
    }
}

#[test]
fn errors_leave_the_state_alone() {
    let mut chain = FilterChain::new(240, 180, FilterConfig::default()).unwrap();
    let ev = Events::new(&[1, 2], &[1, 2], &[100, 200], &[true, false], 240, 180).unwrap();
    chain.push_mask(ev, 1).unwrap();
    let before = chain.stats();
    let early = Events::new(&[1], &[1], &[150], &[true], 240, 180).unwrap();
    let err = chain.push_mask(early, 1).unwrap_err().to_string();
    assert!(err.contains("150") && err.contains("200"), "{err}");
    let other = Events::new(&[1], &[1], &[300], &[true], 346, 260).unwrap();
    assert!(chain.push(other, 1).unwrap_err().to_string().contains("346 x 260"));
    assert_eq!(chain.stats(), before);
}

#[test]
fn empty_streams_give_empty_results() {
    let ev = Events::empty(240, 180).unwrap();
    assert!(keep_mask(ev, FilterConfig::default(), 0).unwrap().is_empty());
    let mut chain = FilterChain::new(240, 180, FilterConfig::default()).unwrap();
    assert!(chain.push(ev, 0).unwrap().is_empty());
    assert_eq!(chain.stats().total.events_in, 0);
    assert!(chain.stats().packets.is_empty());
}

#[test]
fn a_bad_event_late_in_a_large_call_changes_nothing() {
    let s = long_stream(1_300_000, 3);
    for threads in [1, 2] {
        let mut chain = FilterChain::new(240, 180, FilterConfig::default()).unwrap();
        let head = Events::new(&s.x[..1000], &s.y[..1000], &s.t[..1000], &s.p[..1000], 240, 180).unwrap();
        chain.push_mask(head, 1).unwrap();
        let (stats, probe) = (chain.stats(), chain.try_clone().unwrap());
        for (column, at) in [("x", 1_100_000), ("t", 400_000), ("y", 150_000)] {
            let (mut x, mut y, mut t) = (s.x[1000..].to_vec(), s.y[1000..].to_vec(), s.t[1000..].to_vec());
            match column {
                "x" => x[at] = 240,
                "y" => y[at] = 180,
                _ => t[at] = t[at - 1] - 1,
            }
            let cols = Columns::new(&x, &y, &t, &s.p[1000..]);
            let err = chain.push(cols, threads).unwrap_err().to_string();
            assert!(err.contains(&format!("[{at}]")), "{threads} threads, {column}: {err}");
            assert_eq!(chain.stats(), stats);
        }
        // the chain goes on exactly as a chain that never saw the bad calls
        let rest = Events::new(&s.x[1000..], &s.y[1000..], &s.t[1000..], &s.p[1000..], 240, 180).unwrap();
        let mut fresh = probe;
        assert_eq!(chain.push_mask(rest, threads).unwrap(), fresh.push_mask(rest, threads).unwrap());
        assert_eq!(chain.stats(), fresh.stats());
    }
}

#[test]
fn a_bad_event_in_a_large_call_without_statistics_changes_nothing() {
    // Without statistics the checks run inside the filtering pass: the same errors, the same
    // undo. Bad values far outside the sensor, and a decrease at the first event of a block.
    let s = long_stream(700_000, 5);
    for threads in [1, 2] {
        let mut chain = FilterChain::new(240, 180, FilterConfig::default()).unwrap().without_stats();
        chain.set_min_events_per_thread(100_000); // 2 threads split these calls
        let head = Events::new(&s.x[..1000], &s.y[..1000], &s.t[..1000], &s.p[..1000], 240, 180).unwrap();
        chain.push_mask(head, 1).unwrap();
        let probe = chain.try_clone().unwrap();
        for (column, at) in [("x", 600_000), ("y", 250_001), ("t", 1 << 14), ("t", 1), ("x", 0)] {
            let (mut x, mut y, mut t) = (s.x[1000..].to_vec(), s.y[1000..].to_vec(), s.t[1000..].to_vec());
            match column {
                "x" => x[at] = u16::MAX,
                "y" => y[at] = 180,
                _ => t[at] = t[at - 1] - 1,
            }
            let cols = Columns::new(&x, &y, &t, &s.p[1000..]);
            let err = chain.push(cols, threads).unwrap_err().to_string();
            assert!(err.contains(&format!("[{at}]")), "{threads} threads, {column}: {err}");
            let err = chain.push_mask(cols, threads).unwrap_err().to_string();
            assert!(err.contains(&format!("[{at}]")), "{threads} threads, {column}: {err}");
        }
        let rest = Events::new(&s.x[1000..], &s.y[1000..], &s.t[1000..], &s.p[1000..], 240, 180).unwrap();
        let mut fresh = probe;
        assert_eq!(chain.push_mask(rest, threads).unwrap(), fresh.push_mask(rest, threads).unwrap());
    }
}

#[test]
fn a_mask_into_caller_memory_equals_the_returned_mask() {
    let s = long_stream(200_000, 9);
    let ev = Events::new(&s.x, &s.y, &s.t, &s.p, 240, 180).unwrap();
    let want = keep_mask(ev, FilterConfig::default(), 1).unwrap();
    let mut chain = FilterChain::new(240, 180, FilterConfig::default()).unwrap().without_stats();
    let mut mask = vec![true; s.t.len() + 3];
    chain.push_mask_into(ev, 1, &mut mask).unwrap();
    assert_eq!(&mask[..s.t.len()], &want[..]);
    assert_eq!(&mask[s.t.len()..], &[true; 3], "the flags after the packet are left alone");
    let mut short = vec![false; s.t.len() - 1];
    let mut fresh = FilterChain::new(240, 180, FilterConfig::default()).unwrap();
    let err = fresh.push_mask_into(ev, 1, &mut short).unwrap_err().to_string();
    assert!(err.contains("output mask"), "{err}");
}
