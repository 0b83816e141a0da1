//! Node ids (the first node with an id owns it; a later one is a duplicate)
//! and the command line's param overrides sorted by node (an override of a
//! node that is not there is reported here).

use super::{MAX_LISTED, Resolver};
use crate::graph::diagnostic::short_list;
use crate::graph::overrides::ParamOverride;
use crate::graph::parse::RawNode;
use std::collections::HashMap;

/// The graph's node ids.
pub(super) struct NodeIds<'a> {
    /// Each id and the node that owns it.
    pub(super) owner: HashMap<&'a str, usize>,
    /// The ids, sorted (for suggestions and lists).
    pub(super) sorted: Vec<&'a str>,
}

impl<'a> NodeIds<'a> {
    /// Ids: the first node with an id owns it.
    pub(super) fn collect(r: &mut Resolver<'_, '_>, nodes: &'a [RawNode]) -> NodeIds<'a> {
        let mut ids: HashMap<&str, usize> = HashMap::new();
        for (i, node) in nodes.iter().enumerate() {
            let Some(id) = &node.id else { continue };
            if let Some(&first) = ids.get(id.value.as_str()) {
                let first_line = nodes[first]
                    .id
                    .as_ref()
                    .map_or(0, |f| r.map.line_col(f.span.start).0);
                r.push(
                    id.span.clone(),
                    node.key("id"),
                    format!(
                        "duplicate node id `{}` (first defined at line {first_line})",
                        id.value
                    ),
                    Some("node ids must be unique: rename one of them".into()),
                );
            } else {
                ids.insert(id.value.as_str(), i);
            }
        }
        let mut id_list: Vec<&str> = ids.keys().copied().collect();
        id_list.sort_unstable();
        NodeIds {
            owner: ids,
            sorted: id_list,
        }
    }

    /// The overrides of each node; overrides of unknown nodes are reported.
    pub(super) fn overrides_by_node<'o>(
        &self,
        r: &mut Resolver<'_, '_>,
        overrides: &'o [ParamOverride],
    ) -> HashMap<&'o str, Vec<&'o ParamOverride>> {
        let ids = &self.owner;
        let id_list = &self.sorted;
        let mut overrides_of: HashMap<&str, Vec<&ParamOverride>> = HashMap::new();
        for o in overrides {
            if ids.contains_key(o.node.as_str()) {
                overrides_of.entry(o.node.as_str()).or_default().push(o);
            } else {
                let help = r
                    .suggest
                    .did_you_mean(&o.node, id_list.iter().copied())
                    .or_else(|| {
                        Some(format!(
                            "the nodes are: {}",
                            short_list(id_list.iter().copied(), MAX_LISTED)
                        ))
                    });
                r.push_cli(
                    o.key(),
                    format!("`{}`: no node `{}`", o.key(), o.node),
                    help,
                );
            }
        }
        overrides_of
    }
}
