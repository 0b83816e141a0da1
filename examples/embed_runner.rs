//! Embedding radarflow: a program with a plugin of its own (`embed-scale`,
//! which the `radarflow` binary does not have) builds a graph in code (no
//! graph file) and runs it in threads, processes or mixed mode with
//! [`Runner`]. In processes and mixed mode the node processes are this same
//! program: `main` first lets the runner serve a node when it was started as
//! one, so the children have this program's plugins.
//!
//! ```text
//! cargo run --example embed_runner -- processes out.jsonl [FRAMES] [--child-program PATH]
//! ```
//!
//! The graph: `tensor-source` (4 elements, element k of frame n is
//! `1 + n + 0.5 k`) -> `embed-scale` (times 3) -> `stats-sink` writing
//! `out.jsonl`. In mixed mode only `scale` is a process. Exit status: 0
//! when the run succeeded, 1 when a node failed, 2 when it could not run.

use radarflow_core::PluginRegistry;
use radarflow_core::executor::StopSignal;
use radarflow_core::graph::{Graph, GraphBuilder, GraphErrors};
use radarflow_core::prelude::*;
use radarflow_ipc::runner::Runner;
use std::process::ExitCode;

/// `embed-scale`: `out = factor * in` on an f32 tensor `data`; linked only
/// into this program.
struct EmbedScale {
    factor: f32,
}

impl Plugin for EmbedScale {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new(
            "embed-scale",
            "out = factor * in (the embedding example's own plugin).",
        )
        .param(ParamSpec::optional(
            "factor",
            ParamKind::Float,
            ParamValue::Float(3.0),
            "factor",
        ))
        .input(PortSpec::new(
            "in",
            PortSchema::any(),
            "an f32 tensor `data`",
        ))
        .output(PortSpec::new(
            "out",
            PortSchema::any(),
            "tensor `data`, scaled",
        ))
    }

    fn output_schemas(_params: &Params, inputs: &PortSchemas) -> Result<PortSchemas, String> {
        let input = inputs.get("in").ok_or("input `in` is not connected")?;
        let t = input
            .tensor("data")
            .ok_or("input `in` must carry a tensor `data`")?;
        Ok(PortSchemas::from([(
            "out".to_string(),
            PortSchema::tensors(vec![t.clone()]),
        )]))
    }

    fn new(params: &Params, _ctx: &NodeContext) -> Result<Self, PluginError> {
        Ok(EmbedScale {
            factor: params.f32("factor")?,
        })
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let x = inputs.require("in")?.tensor::<f32>("data")?;
        let mut out = outputs.lend_shaped("out", &[x.shape()])?;
        for (o, &i) in out
            .tensor_mut::<f32>("data")?
            .data_mut()
            .iter_mut()
            .zip(x.data())
        {
            *o = self.factor * i;
        }
        outputs.send("out", out)?;
        Ok(Flow::Continue)
    }
}

/// The built-in plugins and this program's own.
fn registry() -> PluginRegistry {
    let mut r = radarflow::builtin_registry();
    r.register::<EmbedScale>();
    r
}

/// source -> scale -> sink, built in code: the builder runs the graph
/// loader's checks (params, inputs, schemas) as for a graph file.
fn graph(
    reg: &mut PluginRegistry,
    mode: &str,
    out: &str,
    frames: i64,
) -> Result<Graph, GraphErrors> {
    GraphBuilder::new("embed-runner")
        .description("a graph built in code")
        .runtime(
            "mode",
            if mode == "processes" {
                "processes"
            } else {
                "threads"
            },
        )
        .node("source", "tensor-source")
        .param("shape", vec![4])
        .param("frames", frames)
        .param("value", 1.0)
        .param("ramp", 0.5)
        .node("scale", "embed-scale")
        .input("in", "source/tensor")
        .set("isolate", mode == "mixed")
        .node("sink", "stats-sink")
        .input("tensor", "scale/out")
        .param("output", out)
        .build(reg)
}

fn main() -> ExitCode {
    let mut runner = Runner::new(registry());
    // Started by a processes-mode or mixed run of this program as one of
    // its nodes: serve it (with this registry) and exit.
    if let Some(code) = runner.serve_child_if_requested() {
        return code;
    }
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(mode), Some(out)) = (args.first(), args.get(1)) else {
        eprintln!(
            "usage: embed_runner threads|processes|mixed OUT.jsonl [FRAMES] [--child-program PATH]"
        );
        return ExitCode::from(2);
    };
    let frames = args
        .get(2)
        .filter(|a| !a.starts_with("--"))
        .and_then(|f| f.parse().ok())
        .unwrap_or(20);
    if let Some(i) = args.iter().position(|a| a == "--child-program")
        && let Some(program) = args.get(i + 1)
    {
        runner = runner.child_program(program);
    }
    let g = match graph(runner.registry_mut(), mode, out, frames) {
        Ok(g) => g,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(2);
        }
    };
    match runner.run(&g, StopSignal::new()) {
        Ok(report) => {
            eprint!("{report}");
            if report.succeeded() {
                ExitCode::SUCCESS
            } else {
                for f in &report.failures {
                    eprintln!("error: {f}");
                }
                ExitCode::from(1)
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
