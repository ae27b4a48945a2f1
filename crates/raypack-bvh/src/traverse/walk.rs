//! The binary BVH loop (steps 2–5 of the [module doc](super)), generic over what a leaf slot
//! holds: triangles for [`super::trace`], instances for the two-level top level.

use super::TraceQuery;
use super::ray_box::{RayData, ray_box};
use crate::validate::TRAVERSE_STACK_SIZE;
use crate::{BvhNode, TraceStats};

pub(super) type Stack = [(u32, f32); TRAVERSE_STACK_SIZE];

pub(super) const EMPTY_STACK: Stack = [(0, 0.0); TRAVERSE_STACK_SIZE];

/// Pops the next node of `stack[..*sp]` still in front of the closest hit `t_closest`;
/// `None` once the stack is empty.
#[inline(always)]
fn pop_in_front(stack: &Stack, sp: &mut usize, t_closest: f32) -> Option<usize> {
    while *sp > 0 {
        *sp -= 1;
        let (i, t) = stack[*sp];
        if t <= t_closest {
            return Some(i as usize);
        }
    }
    None
}

/// Steps 3 and 5 of the loop after node `n` (a leaf's triangles already tested): the node to
/// visit next, or `None` when the ray ends. At an inner node, test both children
/// (`left_or_first` and `+ 1`) against the closest hit `t_closest`; both hit: push the farther
/// with its entry distance and go to the nearer (the left child on a tie); neither: pop. A
/// child out of range or a full stack (only an unvalidated tree gets there) ends the ray.
#[inline(always)]
fn next_node<Q: TraceQuery + ?Sized>(
    r: &RayData,
    nodes: &[BvhNode],
    n: &BvhNode,
    t_closest: f32,
    stack: &mut Stack,
    sp: &mut usize,
    stats: &mut TraceStats,
) -> Option<usize> {
    if n.is_leaf() {
        return pop_in_front(stack, sp, t_closest);
    }
    let c = n.left_or_first as usize;
    if c + 1 >= nodes.len() {
        return None;
    }
    if Q::COUNT {
        stats.boxes_tested += 2;
    }
    let tl = ray_box(r, &nodes[c], t_closest);
    let tr = ray_box(r, &nodes[c + 1], t_closest);
    match (tl, tr) {
        (Some(a), Some(b)) => {
            let (near, far, t_far) = if b < a { (c + 1, c, a) } else { (c, c + 1, b) };
            if *sp == TRAVERSE_STACK_SIZE {
                return None;
            }
            stack[*sp] = (far as u32, t_far);
            *sp += 1;
            if Q::COUNT {
                stats.max_stack = stats.max_stack.max(*sp as u64);
            }
            Some(near)
        }
        (Some(_), None) => Some(c),
        (None, Some(_)) => Some(c + 1),
        (None, None) => pop_in_front(stack, sp, t_closest),
    }
}

/// What the test of one leaf slot found.
pub(super) enum Leaf<H> {
    /// A hit at distance `t` that counts, and the answer it gives.
    Hit(f32, H),
    /// Nothing (or a hit the filter rejected).
    Miss,
    /// The slot is out of range (a corrupt tree): the leaf's other slots are skipped.
    End,
}

/// Steps 2–5 of the loop over `nodes`, from the root: `test(slot, t_closest, stats)` tests the
/// primitive of one leaf slot. The closest hit's answer, `miss` for none; with
/// [`TraceQuery::ANY_HIT`], the first hit found.
#[inline(always)]
pub(super) fn walk<Q: TraceQuery + ?Sized, H: Copy>(
    r: &RayData,
    nodes: &[BvhNode],
    stack: &mut Stack,
    stats: &mut TraceStats,
    miss: H,
    mut test: impl FnMut(usize, f32, &mut TraceStats) -> Leaf<H>,
) -> H {
    let mut best = miss;
    let Some(root) = nodes.first() else {
        return best;
    };
    if Q::COUNT {
        stats.boxes_tested += 1;
    }
    if ray_box(r, root, r.tmax).is_none() {
        return best;
    }
    let mut t_closest = r.tmax;
    let mut sp = 0usize;
    let mut node = 0usize;
    // At most one visit per node in a tree; more means the tree is corrupt.
    let mut budget = nodes.len();
    while budget > 0 {
        budget -= 1;
        if Q::COUNT {
            stats.nodes_visited += 1;
        }
        let n = &nodes[node];
        if n.is_leaf() {
            let first = n.left_or_first as usize;
            for slot in first..first + n.count as usize {
                match test(slot, t_closest, stats) {
                    Leaf::Hit(t, h) => {
                        t_closest = t;
                        best = h;
                        if Q::ANY_HIT {
                            return best;
                        }
                    }
                    Leaf::Miss => {}
                    Leaf::End => break,
                }
            }
        }
        match next_node::<Q>(r, nodes, n, t_closest, stack, &mut sp, stats) {
            Some(i) => node = i,
            None => return best,
        }
    }
    best
}
