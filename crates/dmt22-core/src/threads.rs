//! How many threads a call that splits its events by time runs on: the filter chain, TBR
//! frames and ROI features share this rule, and its one constant.

/// A call splits across threads from this many events per piece (the filter chain, TBR frames
/// and ROI features alike), so threads pay off: a piece costs O(cells) besides its events.
/// Each object can lower it for tests (`set_min_events_per_thread`); results never depend on it.
pub const MIN_EVENTS_PER_THREAD: usize = 1 << 19;

/// Threads for a call on `events` events when `threads` are allowed (0 = all cores), with at
/// least `min_events_per_thread` events per thread; at least 1.
pub(crate) fn threads_for(events: usize, threads: usize, min_events_per_thread: usize) -> usize {
    let most = events / min_events_per_thread.max(1);
    if most < 2 {
        // one thread however many cores: not asked, as `available_parallelism` reads cgroup
        // files (tens of us, the cost of a whole 30 ms packet of a live stream)
        return 1;
    }
    let threads =
        if threads == 0 { std::thread::available_parallelism().map_or(1, |t| t.get()) } else { threads };
    threads.min(most).max(1)
}
