//! Work over many drawables split across the engine's pool ([`crate::fork_join`]): [`map_chunks`]
//! runs a function on each chunk of a slice and returns the chunks' results
//! in order, on the pool when there is more than one chunk; [`map_items`]
//! and [`map_items_into`] do it per item; [`map_passes`] runs a few large
//! jobs side by side. The prepare steps build their per-object passes on it.

/// Items per task. A pool thread claims the next task when it is done
/// with one, so a step waits at its end for the last task claimed, up to a
/// whole task beyond the others: small tasks keep that wait short. At 512,
/// 100 000 objects are 196 tasks, 12 to 13 for each of 16 threads; at
/// 2 048 (before) they were 49, three for most threads and a fourth for
/// one, which the whole step waited for. A task costs the pool about a
/// microsecond to hand out, under 3 % of the objects step's work on 512
/// objects.
pub const CHUNK: usize = 512;

/// `f(first_index, chunk)` for each [`CHUNK`]-sized chunk of `items`, in
/// order; on the pool when there is more than one chunk, else on
/// this thread. An empty slice gives no result.
pub fn map_chunks<T: Sync, U: Send>(items: &[T], f: impl Fn(usize, &[T]) -> U + Sync) -> Vec<U> {
    if items.len() <= CHUNK {
        return if items.is_empty() {
            Vec::new()
        } else {
            vec![f(0, items)]
        };
    }
    let chunks: Vec<_> = items.chunks(CHUNK).enumerate().collect();
    crate::fork_join::global().map(chunks, |(k, chunk)| f(k * CHUNK, chunk))
}

/// `f(index, item)` for every item, in order, computed by [`map_chunks`].
pub fn map_items<T: Sync, U: Send>(items: &[T], f: impl Fn(usize, &T) -> U + Sync) -> Vec<U> {
    let mut out = Vec::with_capacity(items.len());
    map_items_into(items, &mut out, f);
    out
}

/// [`map_items`] appended to `out`: a vector kept from frame to frame
/// keeps its memory, so a frame of 100 000 items allocates only the
/// chunks' small vectors, not a new list the size of them all.
pub fn map_items_into<T: Sync, U: Send>(items: &[T], out: &mut Vec<U>, f: impl Fn(usize, &T) -> U + Sync) {
    out.reserve(items.len());
    for chunk in map_chunks(items, |first, chunk| {
        chunk
            .iter()
            .enumerate()
            .map(|(i, t)| f(first + i, t))
            .collect::<Vec<U>>()
    }) {
        out.extend(chunk);
    }
}

/// `f(job)` for each of a few large jobs (a frame's passes, say), each on
/// its own job of the pool, their results in order; on this
/// thread when there is only one.
pub fn map_passes<J: Send, U: Send>(jobs: impl IntoIterator<Item = J>, f: impl Fn(J) -> U + Sync) -> Vec<U> {
    let mut jobs: Vec<J> = jobs.into_iter().collect();
    if jobs.len() <= 1 {
        return jobs.pop().map(&f).into_iter().collect();
    }
    crate::fork_join::global().map(jobs, f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_come_back_in_order_with_their_first_index() {
        let items: Vec<u32> = (0..5 * CHUNK as u32 + 17).collect();
        let firsts = map_chunks(&items, |first, chunk| (first, chunk.len()));
        assert_eq!(firsts.len(), 6);
        for (k, (first, len)) in firsts.iter().enumerate() {
            assert_eq!(*first, k * CHUNK);
            assert_eq!(*len, if k == 5 { 17 } else { CHUNK });
        }
        let doubled = map_items(&items, |i, v| (i as u32 == *v, v * 2));
        assert!(doubled.iter().all(|(same, _)| *same));
        assert_eq!(
            doubled.iter().map(|d| d.1).sum::<u32>(),
            items.iter().map(|v| v * 2).sum::<u32>()
        );
        assert!(map_chunks(&[] as &[u32], |_, _| 1).is_empty());
        // A few large jobs, each on its own task, come back in order; one
        // runs here; none gives nothing.
        let squares = map_passes(0..5u64, |k| (0..=k * 1000).map(|v| v * v).sum::<u64>());
        assert_eq!(squares.len(), 5);
        for (k, sum) in squares.iter().enumerate() {
            let n = k as u64 * 1000;
            assert_eq!(*sum, n * (n + 1) * (2 * n + 1) / 6, "job {k}");
        }
        assert_eq!(map_passes([3u32], |v| v + 1), [4]);
        assert!(map_passes(std::iter::empty::<u32>(), |v| v).is_empty());
        let mut kept = vec![7u32];
        map_items_into(&items, &mut kept, |i, v| v + i as u32);
        assert_eq!(kept.len(), items.len() + 1);
        assert!(kept[0] == 7 && kept[1..].iter().zip(&items).all(|(k, v)| *k == 2 * v));
    }
}
