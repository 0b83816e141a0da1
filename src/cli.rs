//! The `radarflow` command line.

use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use radarflow_core::PluginRegistry;
use radarflow_core::executor::{self, SendTap, StopSignal, TapSet};
use radarflow_core::graph::{self, Graph, ParamOverride};
use radarflow_foxglove::{LiveTap, LiveView};
use radarflow_ipc::child::ChildArgs;
use radarflow_ipc::runner::{Mode, Plan, RunError, Runner};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::sync::{Arc, OnceLock};

/// Run, check, draw and document radarflow dataflow graphs.
#[derive(Parser, Debug)]
#[command(name = "radarflow", version, about)]
pub struct Cli {
    /// Extra folder to search for shared-library plugins (repeatable; before
    /// `[runtime] plugin_path` and RADARFLOW_PLUGIN_PATH).
    #[arg(long = "plugin-path", global = true, value_name = "DIR")]
    pub plugin_path: Vec<PathBuf>,
    /// Log filter (overrides the graph's `[runtime] log_level`; RUST_LOG
    /// overrides both). Examples: `warn`, `debug`, `radarflow_core=trace`.
    #[arg(long, global = true, value_name = "FILTER")]
    pub log: Option<String>,
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Graph drawing formats.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum GraphFormat {
    /// Graphviz DOT.
    Dot,
    /// Mermaid flowchart (renders on GitHub).
    Mermaid,
}

/// Subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run a graph until its sources end (or Ctrl-C).
    Run {
        /// The graph file.
        graph: PathBuf,
        /// Override a node parameter: `node.param=value` (value in TOML syntax).
        #[arg(long = "set", value_name = "NODE.PARAM=VALUE")]
        set: Vec<String>,
        /// Write the run's metrics (latency, throughput, drops) as JSON.
        #[arg(long, value_name = "FILE")]
        metrics: Option<PathBuf>,
        /// No progress bar.
        #[arg(long)]
        no_progress: bool,
        /// Record the run to this MCAP file (threads mode only for now;
        /// overrides `[runtime] record`).
        #[arg(long, value_name = "FILE.mcap")]
        record: Option<PathBuf>,
        /// The output ports to record, `node/port,...` (default: `[runtime]
        /// record_ports`, else every output port of every node).
        #[arg(long, value_name = "NODE/PORT,...", value_delimiter = ',')]
        record_ports: Vec<String>,
        /// Serve the run live to Foxglove over its WebSocket protocol
        /// (threads mode only for now): depth images, points, poses and
        /// planes, one topic per port. `--live` alone listens on
        /// 127.0.0.1:8765; port 0 picks a free one.
        #[arg(long, value_name = "HOST:PORT", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
        live: Option<String>,
    },
    /// Run a graph with some of its nodes replaced by a recording: the
    /// replaced nodes (default: every source) emit what the file recorded
    /// on their output ports, frame by frame, and the rest runs live.
    Replay {
        /// The recording (`radarflow run GRAPH --record FILE.mcap`).
        file: PathBuf,
        /// The graph file.
        graph: PathBuf,
        /// The nodes to replace, `node,...` (default: every node without
        /// inputs). Every output port of each must be in the file, with the
        /// schema this graph resolves for it.
        #[arg(long, value_name = "NODE,...", value_delimiter = ',')]
        replace: Vec<String>,
        /// Emit frames at this factor of the recorded pace (default 1: the
        /// recorded stamps in real time).
        #[arg(long, value_name = "X", conflicts_with = "fast")]
        speed: Option<f64>,
        /// Emit frames as fast as the graph takes them.
        #[arg(long)]
        fast: bool,
        /// Override a node parameter, as for `run`.
        #[arg(long = "set", value_name = "NODE.PARAM=VALUE")]
        set: Vec<String>,
        /// Write the run's metrics as JSON, as for `run`.
        #[arg(long, value_name = "FILE")]
        metrics: Option<PathBuf>,
        /// No progress bar.
        #[arg(long)]
        no_progress: bool,
    },
    /// Recordings: `record info FILE.mcap`.
    Record {
        /// What to do with a recording.
        #[command(subcommand)]
        command: RecordCommand,
    },
    /// Validate a graph: print every problem, or the resolved graph and the
    /// memory each edge needs.
    Check {
        /// The graph file.
        graph: PathBuf,
        /// Override a node parameter, as for `run`.
        #[arg(long = "set", value_name = "NODE.PARAM=VALUE")]
        set: Vec<String>,
    },
    /// Print a graph as DOT or Mermaid.
    Graph {
        /// The graph file.
        graph: PathBuf,
        /// Output format.
        #[arg(long, value_enum, default_value = "dot")]
        format: GraphFormat,
    },
    /// List the plugins, or document one.
    Plugins {
        /// A plugin name, or a path to a plugin library.
        name: Option<String>,
    },
    /// Draw PNGs of a ColoRadar-layout sequence (calib at SEQUENCE/../calib).
    Render {
        /// The sequence folder.
        sequence: PathBuf,
        /// Output folder.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Frames to draw (0: all).
        #[arg(long, default_value_t = 0)]
        frames: usize,
    },
    /// Internal: run one isolated node of a graph (started by `run`; the
    /// flags are `radarflow_ipc::child::ChildArgs`, plus the global
    /// `--plugin-path` and `--log`).
    #[command(name = "__node", hide = true)]
    Node {
        /// The resolved graph the supervisor wrote.
        #[arg(long)]
        graph: PathBuf,
        /// The graph file it came from (base of relative paths), if any.
        #[arg(long)]
        origin: Option<PathBuf>,
        /// The node to run.
        #[arg(long)]
        node: String,
        /// The run, which names its shared-memory services.
        #[arg(long)]
        run_id: String,
        /// Where to write the node's figures (JSON).
        #[arg(long)]
        report: PathBuf,
        /// Processes that ran this node before in this run (a restart).
        #[arg(long, default_value_t = 0)]
        incarnation: u32,
    },
    /// Simulate a sequence in the ColoRadar layout (DIR/calib, DIR/<scene>_seed<S>).
    Simulate {
        /// Scene kind.
        #[arg(long, value_parser = ["hallway", "lab", "office"])]
        scene: String,
        /// Seed of scene, motion and noise.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Radar frames (5 Hz).
        #[arg(long, default_value_t = 100)]
        frames: u64,
        /// Output folder.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// Train the learned depth net + range classifier on ColoRadar-layout
    /// sequences (LiDAR-supervised); writes safetensors weights.
    Train {
        /// Training sequences: sequence folders or folders of them (repeatable).
        #[arg(long, value_name = "DIR", num_args = 1.., required = true)]
        data: Vec<PathBuf>,
        /// Validation sequences, never trained on (repeatable).
        #[arg(long, value_name = "DIR", num_args = 1.., required = true)]
        val: Vec<PathBuf>,
        /// Epochs in total (a resumed run continues up to this).
        #[arg(long, default_value_t = 10)]
        epochs: usize,
        /// The weights file (its checkpoint goes beside it).
        #[arg(long, value_name = "FILE.safetensors")]
        out: PathBuf,
        /// Frames per step.
        #[arg(long, default_value_t = 4)]
        batch_size: usize,
        /// Adam learning rate.
        #[arg(long, default_value_t = 1e-3)]
        lr: f64,
        /// Seed of initialisation, order and crops.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Azimuth columns per training crop (multiple of 8; 0: full width).
        #[arg(long, default_value_t = 32)]
        crop_azimuth: usize,
        /// At most this many frames per training sequence (0: all).
        #[arg(long, default_value_t = 0)]
        max_frames: usize,
        /// At most this many frames per validation sequence (0: all).
        #[arg(long, default_value_t = 20)]
        val_frames: usize,
        /// Continue from the checkpoint beside --out.
        #[arg(long)]
        resume: bool,
        /// No progress bar.
        #[arg(long)]
        no_progress: bool,
    },
}

/// Subcommands of `record`.
#[derive(Subcommand, Debug)]
pub enum RecordCommand {
    /// Channels (topic, schema, messages), time span, size and compression
    /// of an MCAP file; a file cut short is read up to its last complete
    /// chunk, and said to be.
    Info {
        /// The MCAP file.
        file: PathBuf,
    },
    /// A top-down PNG of a recording: the trajectory of its first pose
    /// channel over the points of its first point-cloud channel.
    Picture {
        /// The recording.
        file: PathBuf,
        /// The PNG to write.
        output: PathBuf,
        /// About this many pixels across.
        #[arg(long, default_value_t = 900)]
        size: usize,
    },
    /// Writes a well-formed copy (summary, index) of what a damaged
    /// recording holds up to its last complete chunk.
    Recover {
        /// The damaged recording (memory-mapped, not changed).
        input: PathBuf,
        /// The file to write.
        output: PathBuf,
    },
}

/// The progress bar, when one is shown, so log lines can be printed above it.
static PROGRESS: OnceLock<ProgressBar> = OnceLock::new();

/// Log output that suspends the progress bar while a line is written.
struct LogWriter;

impl Write for LogWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match PROGRESS.get() {
            Some(pb) => pb.suspend(|| std::io::stderr().write_all(buf))?,
            None => std::io::stderr().write_all(buf)?,
        }
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        std::io::stderr().flush()
    }
}

fn init_logging(cli_filter: Option<&str>, graph_level: &str) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env()
        .or_else(|_| EnvFilter::try_new(cli_filter.unwrap_or(graph_level)))
        .unwrap_or_else(|_| EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(|| LogWriter)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .try_init();
}

/// Checks the `--plugin-path` folders, each of which must be a folder: a mistyped
/// one is an error naming it (exit 2), not a silent skip. Folders of
/// `RADARFLOW_PLUGIN_PATH` that do not exist are only warned about, as stale entries
/// of `PATH` are.
fn check_plugin_paths(cli: &Cli) -> Result<(), ExitCode> {
    for p in &cli.plugin_path {
        if !p.is_dir() {
            let why = if p.exists() {
                "is not a folder"
            } else {
                "does not exist"
            };
            eprintln!("error: --plugin-path {}: {why}", p.display());
            return Err(ExitCode::from(2));
        }
    }
    if let Some(v) = std::env::var_os(radarflow_core::registry::PLUGIN_PATH_ENV) {
        for p in std::env::split_paths(&v).filter(|p| !p.as_os_str().is_empty()) {
            if !p.is_dir() {
                eprintln!(
                    "warning: {}: folder {} does not exist",
                    radarflow_core::registry::PLUGIN_PATH_ENV,
                    p.display()
                );
            }
        }
    }
    Ok(())
}

/// The built-in plugins plus the `--plugin-path` folders (checked, see
/// [`check_plugin_paths`]).
fn registry(cli: &Cli) -> Result<PluginRegistry, ExitCode> {
    check_plugin_paths(cli)?;
    let mut r = crate::builtin_registry();
    r.prepend_search_path(cli.plugin_path.iter().cloned());
    Ok(r)
}

fn overrides(set: &[String]) -> Result<Vec<ParamOverride>, String> {
    set.iter()
        .map(|s| ParamOverride::parse(s).map_err(|e| format!("--set {s}: {e}")))
        .collect()
}

fn load(cli: &Cli, path: &Path, set: &[String]) -> Result<Graph, ExitCode> {
    let overrides = overrides(set).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(2)
    })?;
    let mut reg = registry(cli)?;
    graph::load_graph(path, &mut reg, &overrides).map_err(|errors| {
        eprintln!("{errors}");
        ExitCode::from(2)
    })
}

/// Runs the CLI with these arguments; returns the process exit code
/// (0 ok, 1 a node failed, 2 bad graph or usage, 130 / 143 a run
/// interrupted by SIGINT / SIGTERM).
pub fn main_with(cli: Cli) -> ExitCode {
    match &cli.command {
        Command::Run {
            graph,
            set,
            metrics,
            no_progress,
            record,
            record_ports,
            live,
        } => run(
            &cli,
            graph,
            set,
            metrics.as_deref(),
            *no_progress,
            Record {
                file: record.clone(),
                ports: record_ports.clone(),
            },
            live.as_deref(),
            None,
        ),
        Command::Replay {
            file,
            graph,
            replace,
            speed,
            fast,
            set,
            metrics,
            no_progress,
        } => {
            let pacing = match (fast, speed) {
                (true, _) => radarflow_record::Pacing::Fast,
                (false, None) => radarflow_record::Pacing::Recorded { speed: 1.0 },
                (false, Some(x)) if x.is_finite() && *x > 0.0 => {
                    radarflow_record::Pacing::Recorded { speed: *x }
                }
                (false, Some(x)) => {
                    eprintln!("error: --speed {x}: must be a number above 0 (or use --fast)");
                    return ExitCode::from(2);
                }
            };
            let replay = Replay {
                file: file.clone(),
                replace: replace.clone(),
                pacing,
            };
            run(
                &cli,
                graph,
                set,
                metrics.as_deref(),
                *no_progress,
                Record {
                    file: None,
                    ports: Vec::new(),
                },
                None,
                Some(&replay),
            )
        }
        Command::Record {
            command: RecordCommand::Info { file },
        } => match radarflow_record::info(file) {
            Ok(i) => {
                print!("{i}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {}", error_chain(&e));
                ExitCode::from(1)
            }
        },
        Command::Record {
            command: RecordCommand::Picture { file, output, size },
        } => match radarflow_record::picture(file, output, *size) {
            Ok(d) => {
                println!(
                    "{}: {} poses of {} over {} points of {}{}",
                    output.display(),
                    d.poses,
                    d.poses_topic,
                    d.points,
                    d.points_topic,
                    if d.unplaced > 0 {
                        format!(" ({} clouds without a pose of their frame)", d.unplaced)
                    } else {
                        String::new()
                    }
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {}", error_chain(&e));
                ExitCode::from(1)
            }
        },
        Command::Record {
            command: RecordCommand::Recover { input, output },
        } => match radarflow_record::recover(input, output) {
            Ok(r) => {
                println!("recovered {r}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {}", error_chain(&e));
                ExitCode::from(1)
            }
        },
        Command::Check { graph, set } => match load(&cli, graph, set) {
            Ok(g) => {
                print!("{}", graph::check_report(&g));
                let problems = graph::shm_problems(&g);
                for p in &problems {
                    eprintln!("error: {p}");
                }
                if problems.is_empty() {
                    ExitCode::SUCCESS
                } else {
                    ExitCode::from(2)
                }
            }
            Err(code) => code,
        },
        Command::Graph { graph, format } => match load(&cli, graph, &[]) {
            Ok(g) => {
                match format {
                    GraphFormat::Dot => print!("{}", graph::to_dot(&g)),
                    GraphFormat::Mermaid => print!("{}", graph::to_mermaid(&g)),
                }
                ExitCode::SUCCESS
            }
            Err(code) => code,
        },
        Command::Plugins { name } => plugins(&cli, name.as_deref()),
        Command::Render {
            sequence,
            out,
            frames,
        } => match radarflow_plugin_render::render_sequence(sequence, out, *frames) {
            Ok(n) => {
                println!("wrote {n} frames to {}", out.display());
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(1)
            }
        },
        Command::Node {
            graph,
            origin,
            node,
            run_id,
            report,
            incarnation,
        } => {
            // The same child entry as an embedding program's
            // (`Runner::serve_child_if_requested`), with the built-in plugins.
            let args = ChildArgs {
                graph: graph.clone(),
                origin: origin.clone(),
                node: node.clone(),
                run_id: run_id.clone(),
                report: report.clone(),
                incarnation: *incarnation,
                plugin_paths: cli.plugin_path.clone(),
                extra: Vec::new(),
            };
            let log = cli.log.clone();
            Runner::new(crate::builtin_registry())
                .on_child_start(move |g| init_logging(log.as_deref(), &g.runtime.log_level))
                .serve_child(&args)
        }
        Command::Simulate {
            scene,
            seed,
            frames,
            out,
        } => match radarflow_plugin_sim::cli_simulate(scene, *seed, *frames, out, false) {
            Ok(_) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(1)
            }
        },
        Command::Train {
            data,
            val,
            epochs,
            out,
            batch_size,
            lr,
            seed,
            crop_azimuth,
            max_frames,
            val_frames,
            resume,
            no_progress,
        } => {
            let opts = radarflow_plugin_depth_net::TrainOptions {
                data: data.clone(),
                val: val.clone(),
                epochs: *epochs,
                out: out.clone(),
                batch_size: *batch_size,
                lr: *lr,
                seed: *seed,
                crop_azimuth: *crop_azimuth,
                max_frames: *max_frames,
                val_frames: *val_frames,
                resume: *resume,
                progress: !*no_progress,
                ..Default::default()
            };
            match radarflow_plugin_depth_net::train(&opts, |r| println!("{}", r.line())) {
                Ok(r) => {
                    println!(
                        "wrote {} (checkpoint {}); std baseline threshold {:.3} m (train F {:.3})",
                        out.display(),
                        r.checkpoint.display(),
                        r.std_threshold.0,
                        r.std_threshold.1
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(1)
                }
            }
        }
    }
}

/// The arguments a node process gets beyond its own (the plugin folders go
/// through the runner): the log filter.
fn child_args(cli: &Cli) -> Vec<std::ffi::OsString> {
    match &cli.log {
        Some(l) => vec!["--log".into(), l.into()],
        None => Vec::new(),
    }
}

fn plugins(cli: &Cli, name: Option<&str>) -> ExitCode {
    let reg = match registry(cli) {
        Ok(r) => r,
        Err(code) => return code,
    };
    match name {
        None => {
            for f in reg.all() {
                println!("{}", crate::describe::plugin_line(f.as_ref()));
            }
            for (path, r) in reg.scan() {
                if let Err(e) = r {
                    eprintln!("warning: skipped {}: {e}", path.display());
                }
            }
            ExitCode::SUCCESS
        }
        Some(name) => {
            let cwd = std::env::current_dir().unwrap_or_default();
            match reg.resolve(name, &cwd) {
                Ok(f) => {
                    print!("{}", crate::describe::plugin_page(f.as_ref()));
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(2)
                }
            }
        }
    }
}

/// `--record` and `--record-ports` as given.
struct Record {
    file: Option<PathBuf>,
    ports: Vec<String>,
}

/// The live view of `--live HOST:PORT`, started; refused (exit 2) for a run
/// that is not all in threads, or an address that cannot be served.
fn live_view(g: &Graph, addr: &str) -> Result<Arc<LiveTap>, ExitCode> {
    let mode = Plan::of(g).mode();
    if mode != Mode::Threads {
        eprintln!(
            "error: {}",
            radarflow_ipc::runner::tap_refusal_for("the live view (--live)", "watch it live", mode)
        );
        return Err(ExitCode::from(2));
    }
    let Some((host, port)) = addr
        .rsplit_once(':')
        .and_then(|(h, p)| Some((h, p.parse::<u16>().ok()?)))
    else {
        eprintln!("error: --live {addr:?}: expected HOST:PORT, e.g. 127.0.0.1:8765");
        return Err(ExitCode::from(2));
    };
    match LiveView::start(host, port, radarflow_foxglove::live::DEFAULT_QUEUE, 256) {
        Ok(view) => {
            eprintln!(
                "live view: ws://{host}:{} (in Foxglove: Open connection, Foxglove WebSocket)",
                view.port()
            );
            Ok(Arc::new(LiveTap::new(g, view)))
        }
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            Err(ExitCode::from(2))
        }
    }
}

/// An error and its sources, `: `-joined.
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        text.push_str(&format!(": {s}"));
        source = s.source();
    }
    text
}

/// The recorder a run asks for (`--record`, else `[runtime] record`), if
/// any; refused (exit 2) for a graph not run in threads mode or a port that
/// is not there.
fn recorder(
    g: &Graph,
    record: &Record,
) -> Result<Option<(radarflow_record::Recorder, radarflow_record::RecordCloser)>, ExitCode> {
    let Some(file) = record.file.clone().or_else(|| g.runtime.record.clone()) else {
        if !record.ports.is_empty() {
            eprintln!("error: --record-ports needs --record FILE.mcap (or [runtime] record)");
            return Err(ExitCode::from(2));
        }
        return Ok(None);
    };
    if radarflow_record::unsupported_mode(g).is_some() {
        eprintln!(
            "error: {}",
            radarflow_ipc::runner::tap_refusal(Plan::of(g).mode())
        );
        return Err(ExitCode::from(2));
    }
    let options = radarflow_record::RecordOptions {
        ports: if record.ports.is_empty() {
            g.runtime.record_ports.clone()
        } else {
            record.ports.clone()
        },
        revision: option_env!("RADARFLOW_GIT_REVISION").map(str::to_string),
        ..Default::default()
    };
    match radarflow_record::Recorder::create_with_closer(&file, g, &options) {
        Ok(r) => Ok(Some(r)),
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            Err(ExitCode::from(2))
        }
    }
}

/// `radarflow replay`'s arguments: the file, the nodes to replace, pacing.
struct Replay {
    file: PathBuf,
    replace: Vec<String>,
    pacing: radarflow_record::Pacing,
}

/// The graph of `radarflow replay`: `g` with the nodes of `replay` replaced
/// by the recording. Refused (exit 2, before anything runs) for a graph not
/// run in threads mode, a file that is not a finished radarflow recording,
/// a port missing from it or recorded with another schema, and a graph
/// that would record over the file it replays.
fn replayed(mut g: Graph, replay: &Replay) -> Result<Graph, ExitCode> {
    let refuse = |e: &dyn std::error::Error| {
        eprintln!("error: {}", error_chain(e));
        ExitCode::from(2)
    };
    if let Some(mode) = radarflow_record::unsupported_mode(&g) {
        eprintln!("error: replay works in threads mode only for now; this graph runs in {mode}");
        return Err(ExitCode::from(2));
    }
    if let Some(target) = &g.runtime.record
        && let (Ok(a), Ok(b)) = (target.canonicalize(), replay.file.canonicalize())
        && a == b
    {
        eprintln!(
            "error: the graph's [runtime] record = {} is the file being replayed: it would be overwritten",
            target.display()
        );
        return Err(ExitCode::from(2));
    }
    let recording = radarflow_record::Recording::open(&replay.file).map_err(|e| refuse(&e))?;
    let recording = Arc::new(recording);
    let ids = radarflow_record::replace_nodes(&mut g, &recording, &replay.replace, replay.pacing)
        .map_err(|e| refuse(&e))?;
    tracing::info!(
        "replaying {} from {}",
        ids.join(", "),
        replay.file.display()
    );
    Ok(g)
}

#[allow(clippy::too_many_arguments)]
fn run(
    cli: &Cli,
    path: &Path,
    set: &[String],
    metrics: Option<&Path>,
    no_progress: bool,
    record: Record,
    live: Option<&str>,
    replay: Option<&Replay>,
) -> ExitCode {
    if let Err(code) = check_plugin_paths(cli) {
        return code;
    }
    let overrides = match overrides(set) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let mut runner = Runner::new(crate::builtin_registry())
        .plugin_paths(cli.plugin_path.iter().cloned())
        .child_args(child_args(cli));
    if let Some(m) = metrics {
        runner = runner.metrics_file(m);
    }
    if !no_progress {
        runner = runner.on_progress(show_progress);
    }
    let g = match runner.load(path, &overrides) {
        Ok(g) => g,
        Err(errors) => {
            eprintln!("{errors}");
            return ExitCode::from(2);
        }
    };
    init_logging(cli.log.as_deref(), &g.runtime.log_level);
    let g = match replay {
        None => g,
        Some(r) => match replayed(g, r) {
            Ok(g) => g,
            Err(code) => return code,
        },
    };
    let (recording, closer) = match recorder(&g, &record) {
        Ok(Some((r, c))) => (Some(r), Some(c)),
        Ok(None) => (None, None),
        Err(code) => return code,
    };
    let live = match live.map(|addr| live_view(&g, addr)).transpose() {
        Ok(l) => l,
        Err(code) => return code,
    };
    let taps: Vec<Arc<dyn SendTap>> = recording
        .iter()
        .map(|r| r.tap())
        .chain(live.iter().map(|l| l.clone() as Arc<dyn SendTap>))
        .collect();
    match taps.len() {
        0 => {}
        1 => runner = runner.send_tap(taps[0].clone()),
        _ => runner = runner.send_tap(Arc::new(TapSet::new(taps))),
    }
    let stop = StopSignal::new();
    let on_signal = stop.clone();
    // Processes mode, or threads mode with isolated nodes (mixed): the
    // supervisor runs the children (and, mixed, the other nodes as threads).
    let processes = Plan::of(&g).mode() != Mode::Threads;
    let abort = runner.abort_handle();
    let on_abort = abort.clone();
    let handler = radarflow_ipc::signals::watch_stop_signals(move |n, sig| {
        if n == 0 {
            eprintln!(
                "\nstopping: sources stop, in-flight messages drain (press Ctrl-C again to abort)"
            );
            on_signal.request();
        } else if processes && n == 1 {
            // The supervisor kills and reaps the children, then cleans up.
            eprintln!("aborting");
            on_abort.store(true, Ordering::SeqCst);
        } else {
            // The recording gets its summary (what is queued is skipped).
            if let Some(c) = &closer {
                c.close_now(std::time::Duration::from_secs(2));
            }
            eprintln!("aborted");
            std::process::exit(i32::from(radarflow_ipc::signals::interrupted_exit_code(
                sig,
            )));
        }
    });
    if let Err(e) = handler {
        tracing::warn!("Ctrl-C handling unavailable: {e}");
    }
    tracing::info!(graph = %g.name, nodes = g.nodes.len(), "starting");
    let result = runner.run(&g, stop);
    if let Some(pb) = PROGRESS.get() {
        pb.finish_and_clear();
    }
    if let Some(l) = &live {
        let s = l.live().finish();
        tracing::info!(
            offered = s.offered,
            dropped = s.dropped,
            published = s.published,
            unwatched = s.unwatched,
            "live view: {} of {} messages shown ({} dropped, {} with nobody watching)",
            s.published,
            s.offered,
            s.dropped,
            s.unwatched
        );
    }
    // Finished whatever the run's outcome (a failed node, Ctrl-C).
    let recorded = recording.map(|r| r.finish());
    let record_failed = match &recorded {
        Some(Ok(summary)) if summary.dropped() > 0 => {
            tracing::warn!("{summary}");
            false
        }
        Some(Ok(summary)) => {
            tracing::info!("{summary}");
            false
        }
        Some(Err(e)) => {
            eprintln!("error: recording: {}", error_chain(e));
            true
        }
        None => false,
    };
    match result {
        Ok(report) => {
            let code = finish(&report, abort.load(Ordering::SeqCst));
            if record_failed {
                ExitCode::from(1)
            } else {
                code
            }
        }
        Err(RunError::Metrics {
            path,
            source,
            report,
        }) => {
            eprint!("{report}");
            eprintln!(
                "error: cannot write metrics to {}: {source}",
                path.display()
            );
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

/// The progress bar of a threads-mode run, drawn once the sources say how
/// many frames they will produce.
fn show_progress(p: executor::Progress) {
    let Some(total) = p.total else { return };
    let pb = PROGRESS.get_or_init(|| {
        let pb = ProgressBar::new(total);
        pb.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} frames {per_sec} eta {eta}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        pb
    });
    pb.set_position(p.done.min(total));
}

/// Prints the report (the runner wrote the metrics file); the exit code: 128 +
/// the signal for a run aborted by a second one, 1 when a node failed, else
/// 128 + the signal when SIGINT / SIGTERM interrupted the run (130, 143),
/// else 0.
fn finish(report: &executor::RunReport, aborted: bool) -> ExitCode {
    eprint!("{report}");
    let interrupted = radarflow_ipc::signals::received()
        .map(|sig| ExitCode::from(radarflow_ipc::signals::interrupted_exit_code(sig)));
    if aborted && let Some(code) = interrupted {
        code
    } else if !report.succeeded() {
        for f in &report.failures {
            eprintln!("error: {f}");
        }
        ExitCode::from(1)
    } else if let Some(code) = interrupted {
        code
    } else {
        ExitCode::SUCCESS
    }
}
