//! The object-safe face of a created plugin, and the factories that make them.
//!
//! The executor drives `Box<dyn Node>`s and builds them through
//! `dyn PluginFactory`s, so it does not care whether a plugin is linked in
//! ([`StaticFactory`]) or loaded from a shared library
//! ([`crate::abi::LibraryFactory`]).

use crate::params::Params;
use crate::plugin::{
    Flow, Inputs, NodeContext, Outputs, Plugin, PluginDescriptor, PluginError, PortSchemas,
};
use std::any::Any;
use std::marker::PhantomData;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;

/// A running stage, as the executor sees it.
pub trait Node: Send {
    /// See [`Plugin::start`].
    fn start(&mut self) -> Result<(), PluginError>;
    /// See [`Plugin::process`].
    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError>;
    /// See [`Plugin::stop`].
    fn stop(&mut self) -> Result<(), PluginError>;
    /// See [`Plugin::expected_frames`].
    fn expected_frames(&self) -> Option<u64>;
}

/// Where a plugin comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PluginOrigin {
    /// Linked into this binary.
    Builtin,
    /// Loaded from a shared library.
    Library(PathBuf),
}

impl std::fmt::Display for PluginOrigin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PluginOrigin::Builtin => f.write_str("built in"),
            PluginOrigin::Library(p) => write!(f, "{}", p.display()),
        }
    }
}

/// Makes nodes of one plugin.
pub trait PluginFactory: Send + Sync {
    /// The plugin's descriptor.
    fn descriptor(&self) -> &PluginDescriptor;
    /// Where it was found.
    fn origin(&self) -> PluginOrigin;
    /// See [`Plugin::output_schemas`].
    fn output_schemas(&self, params: &Params, inputs: &PortSchemas) -> Result<PortSchemas, String>;
    /// Creates a node; a panic in the plugin's constructor is an error here.
    fn create(&self, params: &Params, ctx: &NodeContext) -> Result<Box<dyn Node>, PluginError>;
}

/// Text of a panic payload.
pub fn panic_message(payload: &(dyn Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        String::from("(non-string panic payload)")
    }
}

/// Runs `f`, turning a panic into a [`PluginError`] marked as a panic.
pub fn guard<T>(f: impl FnOnce() -> Result<T, PluginError>) -> Result<T, PluginError> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => Err(PluginError::panicked(panic_message(payload.as_ref()))),
    }
}

/// A linked-in plugin's node, with panics caught at each call.
struct Guarded<P>(P);

impl<P: Plugin> Node for Guarded<P> {
    fn start(&mut self) -> Result<(), PluginError> {
        guard(|| self.0.start())
    }
    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        guard(|| self.0.process(inputs, outputs))
    }
    fn stop(&mut self) -> Result<(), PluginError> {
        guard(|| self.0.stop())
    }
    fn expected_frames(&self) -> Option<u64> {
        catch_unwind(AssertUnwindSafe(|| self.0.expected_frames())).unwrap_or(None)
    }
}

/// The factory of a plugin linked into this binary.
pub struct StaticFactory<P> {
    descriptor: PluginDescriptor,
    _plugin: PhantomData<fn() -> P>,
}

impl<P: Plugin> StaticFactory<P> {
    /// The factory of `P`.
    pub fn new() -> StaticFactory<P> {
        StaticFactory {
            descriptor: P::descriptor(),
            _plugin: PhantomData,
        }
    }
}

impl<P: Plugin> Default for StaticFactory<P> {
    fn default() -> Self {
        Self::new()
    }
}

impl<P: Plugin> PluginFactory for StaticFactory<P> {
    fn descriptor(&self) -> &PluginDescriptor {
        &self.descriptor
    }
    fn origin(&self) -> PluginOrigin {
        PluginOrigin::Builtin
    }
    fn output_schemas(&self, params: &Params, inputs: &PortSchemas) -> Result<PortSchemas, String> {
        guard(|| P::output_schemas(params, inputs).map_err(PluginError::new))
            .map_err(|e| e.to_string())
    }
    fn create(&self, params: &Params, ctx: &NodeContext) -> Result<Box<dyn Node>, PluginError> {
        guard(|| P::new(params, ctx)).map(|p| Box::new(Guarded(p)) as Box<dyn Node>)
    }
}
