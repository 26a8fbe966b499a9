//! Scratch memory of the planner's graph searches (A* and Dijkstra on the
//! clearance grid, on the swath planner's samples): the best cost and
//! parent of each node, stamped by search round so that starting a search
//! costs nothing and a search costs time in the nodes it touches, not in
//! the size of the graph; and the open list.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// The integer type a search stores its parents in: `usize`, or `u32` to
/// halve the memory on a graph of millions of nodes.
pub(crate) trait NodeIndex: Copy + Default {
    /// The node `i` (fits: graphs are smaller than the type's range).
    fn from_index(i: usize) -> Self;
    /// The node as an index.
    fn index(self) -> usize;
}

impl NodeIndex for usize {
    fn from_index(i: usize) -> Self {
        i
    }
    fn index(self) -> usize {
        self
    }
}

impl NodeIndex for u32 {
    fn from_index(i: usize) -> Self {
        i as u32
    }
    fn index(self) -> usize {
        self as usize
    }
}

/// An open-list entry: node `idx` with priority `f` and path cost `g`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Entry {
    /// Path cost plus the heuristic.
    pub f: f64,
    /// Path cost from the root.
    pub g: f64,
    /// The node.
    pub idx: usize,
}

impl PartialEq for Entry {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl Eq for Entry {}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Entry {
    /// Max-heap order: lowest `f` first, then highest `g` (deeper, nearer
    /// the goal), then lowest index, so results are deterministic.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .f
            .total_cmp(&self.f)
            .then(self.g.total_cmp(&other.g))
            .then(other.idx.cmp(&self.idx))
    }
}

/// Costs, parents and the open list of one search at a time, reused
/// between searches.
#[derive(Debug, Default)]
pub(crate) struct SearchScratch<P: NodeIndex> {
    dist: Vec<f64>,
    parent: Vec<P>,
    stamp: Vec<u32>,
    round: u32,
    /// The open list.
    pub heap: BinaryHeap<Entry>,
}

impl<P: NodeIndex> SearchScratch<P> {
    /// Starts a new search on a graph of `n` nodes.
    pub fn reset(&mut self, n: usize) {
        if self.stamp.len() != n {
            self.dist = vec![0.0; n];
            self.parent = vec![P::default(); n];
            self.stamp = vec![0; n];
            self.round = 0;
        }
        if self.round == u32::MAX {
            self.stamp.iter_mut().for_each(|s| *s = 0);
            self.round = 0;
        }
        self.round += 1;
        self.heap.clear();
    }

    /// The best known cost to `i` in this search.
    pub fn cost(&self, i: usize) -> f64 {
        if self.stamp[i] == self.round {
            self.dist[i]
        } else {
            f64::INFINITY
        }
    }

    /// Records cost `g` and parent `p` for node `i` (a root is its own parent).
    pub fn set(&mut self, i: usize, g: f64, p: usize) {
        self.stamp[i] = self.round;
        self.dist[i] = g;
        self.parent[i] = P::from_index(p);
    }

    /// The nodes from the search's root to `i`, root first.
    pub fn path_to(&self, mut i: usize) -> Vec<usize> {
        let mut out = vec![i];
        while self.parent[i].index() != i {
            i = self.parent[i].index();
            out.push(i);
        }
        out.reverse();
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_new_round_forgets_the_last_search() {
        let mut s = SearchScratch::<u32>::default();
        s.reset(4);
        s.set(0, 0.0, 0);
        s.set(2, 1.0, 0);
        s.set(3, 2.5, 2);
        assert_eq!(s.path_to(3), [0, 2, 3]);
        assert_eq!(s.cost(3), 2.5);
        assert_eq!(s.cost(1), f64::INFINITY);
        s.reset(4);
        assert_eq!(s.cost(3), f64::INFINITY, "costs are stamped by round");
    }

    #[test]
    fn the_open_list_pops_the_lowest_priority_then_the_deepest() {
        let mut s = SearchScratch::<usize>::default();
        s.reset(3);
        for (f, g, idx) in [(2.0, 0.0, 0), (1.0, 0.5, 1), (1.0, 0.9, 2)] {
            s.heap.push(Entry { f, g, idx });
        }
        let order: Vec<usize> = std::iter::from_fn(|| s.heap.pop().map(|e| e.idx)).collect();
        assert_eq!(order, [2, 1, 0]);
    }
}
