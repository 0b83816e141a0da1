//! Schema propagation, producers first (topological order): each input's
//! schema checked against what its producer sends, then the node's output
//! schemas worked out by its plugin from its params and input schemas
//! (declared outputs it leaves out keep their declared schema), each
//! checked for size.

use super::Resolver;
use super::connect::Connections;
use crate::graph::parse::RawNode;
use crate::node::PluginFactory;
use crate::params::Params;
use crate::plugin::PortSchemas;
use std::sync::Arc;

/// What the propagation found, per node.
pub(super) struct Schemas {
    /// The output schemas (`None`: the node or one of its inputs failed).
    pub(super) outputs: Vec<Option<PortSchemas>>,
    /// The schema arriving at each connected input.
    pub(super) inputs: Vec<PortSchemas>,
}

/// Propagates schemas through the nodes in `topo` order; a node whose
/// inputs, params or cycle check failed, or whose producer has no schema,
/// gets no outputs (and its consumers are skipped in turn).
pub(super) fn propagate(
    r: &mut Resolver<'_, '_>,
    nodes: &[RawNode],
    factories: &[Option<Arc<dyn PluginFactory>>],
    params: &[Option<Params>],
    connections: &Connections,
    in_cycle: &[bool],
    topo: &[usize],
) -> Schemas {
    let n = nodes.len();
    let Connections {
        edges,
        edges_of,
        inputs_ok,
    } = connections;
    let mut outputs: Vec<Option<PortSchemas>> = vec![None; n];
    let mut input_schemas: Vec<PortSchemas> = vec![PortSchemas::new(); n];
    for &i in topo {
        let node = &nodes[i];
        let Some(f) = &factories[i] else { continue };
        let d = f.descriptor();
        let mut ok = inputs_ok[i] && !in_cycle[i] && params[i].is_some();
        for e in edges_of[i].iter().map(|&k| &edges[k]) {
            let Some(given) = outputs[e.producer]
                .as_ref()
                .and_then(|o| o.get(&e.from_port))
            else {
                ok = false;
                continue;
            };
            let want = &d
                .inputs
                .iter()
                .find(|p| p.name == e.port)
                .expect("checked above")
                .schema;
            match want.check_accepts(given) {
                Ok(()) => {
                    input_schemas[i].insert(e.port.clone(), given.clone());
                }
                Err(msg) => {
                    r.push(
                        e.span.clone(),
                        node.key(&format!("inputs.{}", e.port)),
                        format!(
                            "{}: input `{}` {msg} (from {:?})",
                            node.label(),
                            e.port,
                            e.from
                        ),
                        Some(format!(
                            "`{}` sends {given}; input `{}` of plugin `{}` accepts {want}",
                            e.from, e.port, d.name
                        )),
                    );
                    ok = false;
                }
            }
        }
        if !ok {
            continue;
        }
        let p = params[i].as_ref().expect("checked above");
        match f.output_schemas(p, &input_schemas[i]) {
            Ok(mut s) => {
                for declared in &d.outputs {
                    s.entry(declared.name.clone())
                        .or_insert_with(|| declared.schema.clone());
                }
                let too_large: Vec<String> = s
                    .iter()
                    .filter_map(|(port, schema)| {
                        schema
                            .check_size()
                            .err()
                            .map(|e| format!("output `{port}`: {e}"))
                    })
                    .collect();
                if too_large.is_empty() {
                    outputs[i] = Some(s);
                } else {
                    r.push(
                        node.header.clone(),
                        node.key("params"),
                        format!("{}: {}", node.label(), too_large.join("; ")),
                        Some("check the shape params of this node".to_string()),
                    );
                }
            }
            Err(e) => r.push(
                node.header.clone(),
                node.key(""),
                format!(
                    "{}: plugin `{}` cannot work out its outputs: {e}",
                    node.label(),
                    d.name
                ),
                None,
            ),
        }
    }
    Schemas {
        outputs,
        inputs: input_schemas,
    }
}
