//! Error types. Every fallible public call returns [`Result`]; nothing in the library panics
//! on bad input.

use std::path::PathBuf;

pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Process exit codes (README documents them).
pub mod exit_code {
    /// The mesh was read but is invalid (`overmend check`).
    pub const INVALID_MESH: i32 = 1;
    /// An input file could not be read or parsed, or arguments are wrong.
    pub const BAD_INPUT: i32 = 2;
    /// A geometric kernel or a pipeline stage failed.
    pub const FAILED: i32 = 3;
}

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be opened, read or written.
    #[error("{}: {source}", file.display())]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A file's content is malformed. `line` is 1-based where the format has lines.
    #[error("{}{}: {msg}", file.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
    Parse {
        file: PathBuf,
        line: Option<usize>,
        msg: String,
    },
    /// The file extension names no format overmend knows.
    #[error("{}: unknown mesh format (expected .msh, .vtk, .vtu, .su2, .ugrid, .cgns, or an OpenFOAM case folder: a path ending in '/')", file.display())]
    UnknownFormat { file: PathBuf },
    /// A mesh cannot be represented in the requested format or operation.
    #[error("{0}")]
    Unsupported(String),
    /// A mesh is geometrically or topologically invalid.
    #[error("invalid mesh: {0}")]
    InvalidMesh(String),
    #[error(transparent)]
    Kernel(#[from] KernelError),
    /// A kernel failed inside a merge: the component and the pipeline stage it was in.
    #[error("component '{component}', stage {stage}: {source}")]
    KernelStage {
        component: String,
        stage: &'static str,
        #[source]
        source: KernelError,
    },
    /// A component mesh cannot take part in an overset merge; `component` names it.
    #[error("component '{component}': {msg}")]
    Component { component: String, msg: String },
    /// Two components cannot be merged with each other (they do not overlap, their walls
    /// cross, ...).
    #[error("components '{first}' and '{second}': {msg}")]
    Components {
        first: String,
        second: String,
        msg: String,
    },
    /// An option value is wrong (e.g. a criterion expression that does not parse).
    #[error("{0}")]
    BadOption(String),
    /// An external program overmend calls (OpenFOAM's checkMesh, ...) is not installed.
    #[error("{tool} is not available: {msg}")]
    ToolUnavailable { tool: String, msg: String },
}

impl Error {
    pub fn parse(file: impl Into<PathBuf>, line: Option<usize>, msg: impl Into<String>) -> Self {
        Error::Parse {
            file: file.into(),
            line,
            msg: msg.into(),
        }
    }

    pub fn io(file: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            file: file.into(),
            source,
        }
    }

    /// Names the component and stage of a kernel failure (other errors pass unchanged).
    pub fn in_stage(self, component: &str, stage: &'static str) -> Self {
        match self {
            Error::Kernel(source) => Error::KernelStage {
                component: component.to_string(),
                stage,
                source,
            },
            other => other,
        }
    }

    /// The exit code the CLI uses for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Io { .. }
            | Error::Parse { .. }
            | Error::UnknownFormat { .. }
            | Error::Component { .. }
            | Error::Components { .. }
            | Error::BadOption(_) => exit_code::BAD_INPUT,
            Error::InvalidMesh(_) => exit_code::INVALID_MESH,
            Error::Unsupported(_)
            | Error::Kernel(_)
            | Error::KernelStage { .. }
            | Error::ToolUnavailable { .. } => exit_code::FAILED,
        }
    }
}

/// TetGen's thrown error codes (tetgen.h, `terminatetetgen`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TetGenFailure {
    OutOfMemory,
    InternalError,
    SelfIntersection,
    TinyFeature,
    CloseFacets,
    BadInput,
    Other(i32),
}

impl TetGenFailure {
    pub fn from_code(code: i32) -> Self {
        match code {
            1 => Self::OutOfMemory,
            2 => Self::InternalError,
            3 => Self::SelfIntersection,
            4 => Self::TinyFeature,
            5 => Self::CloseFacets,
            10 => Self::BadInput,
            c => Self::Other(c),
        }
    }

    pub fn describe(&self) -> String {
        match self {
            Self::OutOfMemory => "out of memory (code 1)".into(),
            Self::InternalError => "internal error (code 2)".into(),
            Self::SelfIntersection => "the PLC has self-intersecting facets (code 3)".into(),
            Self::TinyFeature => "a feature is smaller than the tolerance (code 4)".into(),
            Self::CloseFacets => "two facets are nearly coplanar and very close (code 5)".into(),
            Self::BadInput => "invalid input (code 10)".into(),
            Self::Other(c) => format!("unknown error code {c}"),
        }
    }
}

/// A failure inside a geometric kernel, C++ or native.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KernelError {
    /// The requested backend was not compiled in.
    #[error("{what} needs the `{feature}` feature, which this build of overmend does not have")]
    Unavailable {
        what: &'static str,
        feature: &'static str,
    },
    /// The chosen backend has no implementation of a kernel the stage needs; `fix` says
    /// what to do instead.
    #[error("{what} is not available with the {backend} kernels: {fix}")]
    NotInBackend {
        what: &'static str,
        backend: &'static str,
        fix: &'static str,
    },
    /// TetGen threw an error code.
    #[error("TetGen failed: {}", .0.describe())]
    TetGen(TetGenFailure),
    /// CGAL threw (precondition, assertion or other exception); the message is CGAL's.
    #[error("CGAL failed in {op}: {msg}")]
    Cgal { op: &'static str, msg: String },
    /// TetGen's shim threw something other than TetGen's own error code.
    #[error("TetGen failed in {op}: {msg}")]
    TetGenException { op: &'static str, msg: String },
    /// The native (spade-based) kernels failed on input that passed their checks: spade
    /// refused a point or panicked, or refinement did not finish; the message says which.
    #[error("native kernel failed in {op}: {msg}")]
    Native { op: &'static str, msg: String },
    /// Constraint segments cross and the policy forbids splitting them.
    #[error("constraint segments {a} and {b} cross")]
    CrossingConstraints { a: usize, b: usize },
    /// The input to a kernel is malformed (index out of range, NaN coordinate, ...).
    #[error("invalid kernel input: {0}")]
    InvalidInput(String),
    /// The kernel is compiled in but cannot run safely in this process; the message says why.
    #[error("{0}")]
    UnsafeToRun(String),
}
