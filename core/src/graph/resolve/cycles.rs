//! Cycles: one diagnostic per strongly connected component (the shortest
//! cycle through its first node, reported at the input that closes it), and
//! the topological order the runtime starts nodes in.

use super::connect::Connections;
use super::{RawEdge, Resolver};
use crate::graph::parse::RawNode;
use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap, HashMap};

/// Reports one cycle per strongly connected component; returns which nodes
/// are on one.
pub(super) fn report_cycles(
    r: &mut Resolver<'_, '_>,
    nodes: &[RawNode],
    connections: &Connections,
) -> Vec<bool> {
    let edges = &connections.edges;
    let edges_of = &connections.edges_of;
    let n = nodes.len();
    let mut succ: Vec<Vec<usize>> = vec![Vec::new(); n];
    for e in edges {
        succ[e.producer].push(e.consumer);
    }
    let comp = tarjan(&succ);
    let mut in_cycle = vec![false; n];
    let mut members: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for (i, &c) in comp.iter().enumerate() {
        members.entry(c).or_default().push(i);
    }
    let mut cycles: Vec<Vec<usize>> = members.into_values().filter(|m| m.len() > 1).collect();
    cycles.sort();
    for scc in cycles {
        for &i in &scc {
            in_cycle[i] = true;
        }
        // Shortest path start -> ... -> start inside the component.
        let start = scc[0];
        let mut prev: HashMap<usize, usize> = HashMap::new();
        let mut queue = std::collections::VecDeque::from([start]);
        let mut last = None;
        'bfs: while let Some(u) = queue.pop_front() {
            for &v in &succ[u] {
                if comp[v] != comp[start] {
                    continue;
                }
                if v == start {
                    last = Some(u);
                    break 'bfs;
                }
                if let std::collections::hash_map::Entry::Vacant(e) = prev.entry(v) {
                    e.insert(u);
                    queue.push_back(v);
                }
            }
        }
        let Some(last) = last else { continue };
        let mut path = vec![last];
        while let Some(&p) = prev.get(path.last().expect("non-empty")) {
            path.push(p);
        }
        if *path.last().expect("non-empty") != start {
            path.push(start);
        }
        path.reverse();
        let label = |i: usize| nodes[i].id.as_ref().map_or("?", |id| id.value.as_str());
        let mut text: Vec<&str> = path.iter().map(|&i| label(i)).collect();
        text.push(label(start));
        let closing = edges_of[start]
            .iter()
            .map(|&k| &edges[k])
            .find(|e| e.producer == last)
            .expect("edge on the path");
        let node = &nodes[start];
        r.push(
            closing.span.clone(),
            node.key(&format!("inputs.{}", closing.port)),
            format!(
                "{}: input `{}` = {:?} closes a cycle: {}",
                node.label(),
                closing.port,
                closing.from,
                text.join(" -> ")
            ),
            Some(
                "a graph must be acyclic: remove or redirect one of the inputs on this cycle"
                    .into(),
            ),
        );
    }
    in_cycle
}

/// Component number of each node (Tarjan's algorithm, iterative).
fn tarjan(succ: &[Vec<usize>]) -> Vec<usize> {
    let n = succ.len();
    let mut index = vec![usize::MAX; n];
    let mut low = vec![0; n];
    let mut on_stack = vec![false; n];
    let mut stack = Vec::new();
    let mut comp = vec![usize::MAX; n];
    let mut next = 0;
    let mut ncomp = 0;
    for root in 0..n {
        if index[root] != usize::MAX {
            continue;
        }
        let mut call: Vec<(usize, usize)> = vec![(root, 0)];
        index[root] = next;
        low[root] = next;
        next += 1;
        stack.push(root);
        on_stack[root] = true;
        while let Some(&mut (v, ref mut k)) = call.last_mut() {
            if let Some(&w) = succ[v].get(*k) {
                *k += 1;
                if index[w] == usize::MAX {
                    index[w] = next;
                    low[w] = next;
                    next += 1;
                    stack.push(w);
                    on_stack[w] = true;
                    call.push((w, 0));
                } else if on_stack[w] {
                    low[v] = low[v].min(index[w]);
                }
                continue;
            }
            call.pop();
            if let Some(&(parent, _)) = call.last() {
                low[parent] = low[parent].min(low[v]);
            }
            if low[v] == index[v] {
                while let Some(w) = stack.pop() {
                    on_stack[w] = false;
                    comp[w] = ncomp;
                    if w == v {
                        break;
                    }
                }
                ncomp += 1;
            }
        }
    }
    comp
}

/// Kahn's algorithm, taking the earliest node in file order when several
/// are ready.
pub(super) fn topo_order(n: usize, edges: &[RawEdge]) -> Vec<usize> {
    let mut indegree = vec![0usize; n];
    let mut succ: Vec<Vec<usize>> = vec![Vec::new(); n];
    for e in edges {
        indegree[e.consumer] += 1;
        succ[e.producer].push(e.consumer);
    }
    let mut ready: BinaryHeap<Reverse<usize>> =
        (0..n).filter(|&i| indegree[i] == 0).map(Reverse).collect();
    let mut order = Vec::with_capacity(n);
    while let Some(Reverse(u)) = ready.pop() {
        order.push(u);
        for &v in &succ[u] {
            indegree[v] -= 1;
            if indegree[v] == 0 {
                ready.push(Reverse(v));
            }
        }
    }
    order
}
