//! Observation frames: one step's values of every registry variable.
//!
//! A [`Frame`] holds the values in registry order, as `f64` (ints whole, bools 0/1),
//! and is read by [`VarIndex`]. A [`FrameBuilder`] fills a frame from the host's
//! signal values each step: source variables are copied by precomputed index,
//! derived (`expr`) variables are evaluated in lowered form (see `lowered`), or by
//! the Rhai interpreter when an expression is outside that subset. Nothing in
//! [`FrameBuilder::fill`] looks a name up or allocates.

use crate::error::{EvalError, EvalErrorKind};
use crate::limits::Limits;
use crate::lowered::{lower_value, Locals, LoweredValue};
use crate::registry::{Derivation, Registry, VarIndex, VarType};
use crate::rhai_engine::RhaiCore;
use rhai::{Dynamic, Stmt};

/// One step's value of every registry variable, in registry order.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    values: Vec<f64>,
}

impl Frame {
    /// A frame with every variable at its registry default (0 where there is none).
    pub fn defaults(registry: &Registry) -> Self {
        Self {
            values: registry
                .variables()
                .iter()
                .map(|v| v.default.unwrap_or(0.0))
                .collect(),
        }
    }

    /// The value of variable `v`.
    #[inline]
    pub fn get(&self, v: VarIndex) -> f64 {
        self.values[v.0]
    }

    /// Sets variable `v`.
    #[inline]
    pub fn set(&mut self, v: VarIndex, value: f64) {
        self.values[v.0] = value;
    }

    /// All values, in registry order.
    #[inline]
    pub fn values(&self) -> &[f64] {
        &self.values
    }
}

/// Fills frames from host signals: copies sources, evaluates derived expressions.
pub struct FrameBuilder {
    /// `(variable, signal index)` for every source variable.
    sources: Vec<(VarIndex, usize)>,
    derived: Vec<DerivedVar>,
    core: RhaiCore,
}

struct DerivedVar {
    target: VarIndex,
    ty: VarType,
    name: String,
    /// `let <read> = obs.<read>; ...; (<expr>)`, compiled once.
    stmts: Vec<Stmt>,
    /// The same in lowered form, when the expression is in the lowered subset.
    lowered: Option<(LoweredValue, Locals)>,
}

impl FrameBuilder {
    /// A builder for `registry`; derived expressions are compiled here, once.
    pub fn new(registry: &Registry) -> Result<Self, EvalError> {
        let core = RhaiCore::new(registry, &Limits::default());
        let mut sources = Vec::new();
        let mut derived = Vec::new();
        for (i, var) in registry.variables().iter().enumerate() {
            match &var.derivation {
                Derivation::Source { index, .. } => sources.push((VarIndex(i), *index)),
                Derivation::Expr { text, reads } => {
                    // The registry checked `text` compiles as an expression over earlier
                    // variables; bind those by name, read from the frame by index.
                    let mut src = String::new();
                    for r in reads {
                        let n = &registry.get(*r).name;
                        src.push_str(&format!("let {n} = obs.{n};\n"));
                    }
                    src.push('(');
                    src.push_str(text);
                    src.push_str("\n)");
                    let ast = core.engine.compile(&src).map_err(|e| {
                        EvalError::new(
                            EvalErrorKind::Runtime,
                            format!("registry expr of `{}` does not compile: {e}", var.name),
                        )
                    })?;
                    let lowered = lower_value(ast.statements(), registry).ok().map(|v| {
                        let locals = v.locals();
                        (v, locals)
                    });
                    derived.push(DerivedVar {
                        target: VarIndex(i),
                        ty: var.ty,
                        name: var.name.clone(),
                        stmts: ast.statements().to_vec(),
                        lowered,
                    });
                }
            }
        }
        Ok(Self {
            sources,
            derived,
            core,
        })
    }

    /// Whether the registry has derived variables (whose evaluation costs more than a copy).
    pub fn has_derived(&self) -> bool {
        !self.derived.is_empty()
    }

    /// Fills `frame` from `signals` (in the host catalogue's order).
    ///
    /// A derived expression that fails, or yields a value of the wrong type, is an
    /// [`EvalError`] naming the variable.
    pub fn fill(&mut self, signals: &[f64], frame: &mut Frame) -> Result<(), EvalError> {
        for &(var, signal) in &self.sources {
            frame.values[var.0] = signals[signal];
        }
        self.compute_derived(frame)
    }

    /// Recomputes the derived variables of `frame` from its other values.
    pub fn compute_derived(&mut self, frame: &mut Frame) -> Result<(), EvalError> {
        self.compute_derived_except(frame, &[])
    }

    /// Like [`FrameBuilder::compute_derived`], but keeps the variables whose entry in
    /// `fixed` is true (a reward test case that sets a derived variable directly).
    pub fn compute_derived_except(
        &mut self,
        frame: &mut Frame,
        fixed: &[bool],
    ) -> Result<(), EvalError> {
        if self.derived.is_empty() {
            return Ok(());
        }
        if self.derived.iter().all(|d| d.lowered.is_some()) {
            return self.compute_lowered(frame, fixed);
        }
        self.core.obs_mut().copy_from_slice(&frame.values);
        for d in &self.derived {
            if fixed.get(d.target.0).copied().unwrap_or(false) {
                continue;
            }
            self.core.begin(0);
            let value = self
                .core
                .run(&d.stmts)
                .map_err(|e| e.in_component(format!("registry variable {}", d.name)))?;
            let v = number_of(&value, d.ty).ok_or_else(|| {
                EvalError::new(
                    EvalErrorKind::Type,
                    format!(
                        "registry variable `{}` is {}, but its expr gave {} ({value})",
                        d.name,
                        d.ty,
                        value.type_name()
                    ),
                )
            })?;
            frame.values[d.target.0] = v;
            self.core.obs_mut()[d.target.0] = v;
        }
        Ok(())
    }
}
impl FrameBuilder {
    /// Every derived variable in lowered form: read straight from the frame.
    fn compute_lowered(&mut self, frame: &mut Frame, fixed: &[bool]) -> Result<(), EvalError> {
        for d in &mut self.derived {
            if fixed.get(d.target.0).copied().unwrap_or(false) {
                continue;
            }
            let (value, locals) = d.lowered.as_mut().expect("checked by the caller");
            let v = value
                .evaluate(&frame.values, locals)
                .map_err(|e| e.in_component(format!("registry variable {}", d.name)))?;
            if !d.ty.admits(v) {
                return Err(EvalError::new(
                    EvalErrorKind::Type,
                    format!(
                        "registry variable `{}` is {}, but its expr gave {v}",
                        d.name, d.ty
                    ),
                ));
            }
            frame.values[d.target.0] = v;
        }
        Ok(())
    }

    /// From now on, evaluate derived variables with the Rhai interpreter (the reference
    /// the lowered form is tested against).
    pub fn force_interpreter(&mut self) {
        for d in &mut self.derived {
            d.lowered = None;
        }
    }

    /// Whether every derived variable is evaluated in lowered form (no interpreter per step).
    pub fn is_lowered(&self) -> bool {
        self.derived.iter().all(|d| d.lowered.is_some())
    }
}

/// A Rhai value as a frame value of type `ty`, if it fits.
fn number_of(value: &Dynamic, ty: VarType) -> Option<f64> {
    let v = if let Ok(f) = value.as_float() {
        f
    } else if let Ok(i) = value.as_int() {
        i as f64
    } else if let Ok(b) = value.as_bool() {
        f64::from(u8::from(b))
    } else {
        return None;
    };
    ty.admits(v).then_some(v)
}
