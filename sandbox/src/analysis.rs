//! Static checks of a compiled Rhai reward, before anything runs.
//!
//! `analyse_reward` walks the whole AST — every branch, every helper function — and
//! lists each `obs.<name>` the script reads. It also enforces the one rule that makes
//! that list complete: the observation is only ever read as `obs.<name>`. Dynamic
//! indexing (`obs["x"]`), aliasing (`let o = obs`) and method calls on `obs` are
//! rejected, and a helper that receives `obs` must call its parameter `obs` too.
//!
//! `expression_reads` does the same for a registry `expr`, whose variables are
//! plain names.

use crate::error::CompileError;
use crate::registry::{Registry, VarType};
use crate::source_text::LineCol;
use rhai::{ASTNode, Expr, Position, Stmt, AST};
use std::collections::{BTreeMap, HashMap};

/// The name the observation goes by in reward scripts.
pub const OBS: &str = "obs";

/// One variable a script reads, at its first use.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ObsRead {
    /// The registry variable name.
    pub name: String,
    /// Where the script first reads it.
    pub pos: LineCol,
}

/// Converts a Rhai position to ours.
pub(crate) fn line_col(pos: Position) -> LineCol {
    LineCol::new(
        pos.line().unwrap_or(0) as u32,
        pos.position().unwrap_or(0) as u32,
    )
}

/// What a reward's AST reads and how it is shaped.
#[derive(Debug, Clone)]
pub(crate) struct RewardShape {
    /// Every observation variable read, in the order they first appear in the source text.
    pub reads: Vec<ObsRead>,
}

/// Checks the reward's shape and lists the variables it reads.
///
/// Errors: no `fn reward(obs)`, or a use of `obs` other than `obs.<name>` or passing
/// it on to a helper's `obs` parameter.
pub(crate) fn analyse_reward(ast: &AST, origin: &str) -> Result<RewardShape, CompileError> {
    let functions: HashMap<(&str, usize), Vec<&str>> = ast
        .iter_fn_def()
        .map(|f| {
            (
                (f.name.as_str(), f.params.len()),
                f.params.iter().map(|p| p.as_str()).collect(),
            )
        })
        .collect();
    match functions.get(&("reward", 1)) {
        Some(params) if params[0] == OBS => {}
        Some(params) => {
            return Err(CompileError::new(
                origin,
                LineCol::default(),
                format!(
                    "the reward function must be declared `fn reward(obs)`, not `fn reward({})`",
                    params[0]
                ),
            ))
        }
        None => {
            return Err(CompileError::new(
                origin,
                LineCol::default(),
                "the script defines no `fn reward(obs)` (it must return a map of components)",
            ))
        }
    }

    // The walk visits functions in the AST's internal (hash) order, which differs
    // between machines; everything it reports is therefore ordered by source
    // position afterwards, so the result depends on the script text alone.
    let mut reads: BTreeMap<String, LineCol> = BTreeMap::new();
    let mut problem: Option<CompileError> = None;
    ast.walk(&mut |path: &[ASTNode]| {
        let Some(ASTNode::Expr(expr)) = path.last() else {
            return true;
        };
        let mut fail = |pos: Position, message: String| {
            let at = line_col(pos);
            if problem.as_ref().is_none_or(|p| key(at) < key(p.pos)) {
                problem = Some(CompileError::new(origin, at, message));
            }
        };
        match expr {
            Expr::Dot(x, _, pos) if is_obs(&x.lhs) => match first_property(&x.rhs) {
                Some(name) => {
                    let at = line_col(*pos);
                    let first = reads.entry(name.to_string()).or_insert(at);
                    if key(at) < key(*first) {
                        *first = at;
                    }
                }
                None => fail(
                    *pos,
                    "only `obs.<name>` may follow `obs.`: methods and computed names are not allowed".into(),
                ),
            },
            Expr::Index(x, _, pos) if is_obs(&x.lhs) => fail(
                *pos,
                "`obs[...]` is not allowed: read a registry variable as `obs.<name>` so it can be checked".into(),
            ),
            Expr::Variable(v, _, pos) if v.1.as_str() == OBS => {
                if let Err(message) = check_obs_use(path, expr, &functions) {
                    fail(*pos, message);
                }
            }
            _ => {}
        }
        true
    });
    if let Some(p) = problem {
        return Err(p);
    }
    let mut reads: Vec<ObsRead> = reads
        .into_iter()
        .map(|(name, pos)| ObsRead { name, pos })
        .collect();
    reads.sort_by_key(|r| key(r.pos));
    Ok(RewardShape { reads })
}

/// The type of an operand the registry or the text itself gives.
fn static_type(expr: &Expr, registry: &Registry) -> Option<(VarType, String)> {
    match expr {
        Expr::Dot(x, ..) if is_obs(&x.lhs) => {
            let name = match &x.rhs {
                Expr::Property(p, _) => p.2.as_str(),
                _ => return None,
            };
            let var = registry.by_name(name)?;
            Some((var.ty, format!("`obs.{name}` is {}", var.ty.as_str())))
        }
        Expr::BoolConstant(b, _) => Some((VarType::Bool, format!("`{b}` is bool"))),
        Expr::IntegerConstant(i, _) => Some((VarType::Int, format!("`{i}` is int"))),
        Expr::FloatConstant(f, _) => Some((VarType::Float, format!("`{f}` is float"))),
        _ => None,
    }
}

/// Comparisons of a bool with a number (`obs.collision == 1`), which Rhai evaluates
/// to `false` (or `true` for `!=`) without an error, whatever the values: the mistake
/// runs and silently never pays. The registry knows every variable's type, so each
/// is reported, in source order, as a warning (the script still runs).
pub(crate) fn type_warnings(ast: &AST, registry: &Registry, origin: &str) -> Vec<CompileError> {
    let mut out: Vec<CompileError> = Vec::new();
    ast.walk(&mut |path: &[ASTNode]| {
        let Some(ASTNode::Expr(Expr::FnCall(call, pos))) = path.last() else {
            return true;
        };
        let op = call.name.as_str();
        if !matches!(op, "==" | "!=" | "<" | ">" | "<=" | ">=") || call.args.len() != 2 {
            return true;
        }
        let (Some((a, da)), Some((b, db))) = (
            static_type(&call.args[0], registry),
            static_type(&call.args[1], registry),
        ) else {
            return true;
        };
        if (a == VarType::Bool) != (b == VarType::Bool) {
            let always = if op == "!=" { "true" } else { "false" };
            out.push(CompileError::new(
                origin,
                line_col(*pos),
                format!(
                    "`{op}` compares a bool with a number ({da}, {db}): Rhai makes it {always} whatever the values; compare a bool with `true` or `false`"
                ),
            ));
        }
        true
    });
    out.sort_by_key(|w| key(w.pos));
    out.dedup();
    out
}

/// Orders source positions: line first, then column.
fn key(at: LineCol) -> (u32, u32) {
    (at.line, at.col)
}

fn is_obs(expr: &Expr) -> bool {
    matches!(expr, Expr::Variable(v, ..) if v.1.as_str() == OBS)
}

/// The property name at the head of the right-hand side of `obs.`.
fn first_property(rhs: &Expr) -> Option<&str> {
    match rhs {
        Expr::Property(p, _) => Some(p.2.as_str()),
        Expr::Dot(x, ..) | Expr::Index(x, ..) => first_property(&x.lhs),
        _ => None,
    }
}

/// A bare `obs` is fine as the left of `obs.<name>`, or as an argument in the
/// position of a helper's parameter that is itself called `obs`.
fn check_obs_use(
    path: &[ASTNode],
    this: &Expr,
    functions: &HashMap<(&str, usize), Vec<&str>>,
) -> Result<(), String> {
    let parent = path.len().checked_sub(2).map(|i| &path[i]);
    match parent {
        // `obs.<...>` and `obs[...]`: the parent is judged (and reported) on its own.
        Some(ASTNode::Expr(Expr::Dot(x, ..) | Expr::Index(x, ..)))
            if std::ptr::eq(&x.lhs, this) =>
        {
            Ok(())
        }
        Some(ASTNode::Expr(Expr::FnCall(call, _))) | Some(ASTNode::Stmt(Stmt::FnCall(call, _))) => {
            let Some(arg) = call.args.iter().position(|a| std::ptr::eq(a, this)) else {
                return Err(misuse());
            };
            match functions.get(&(call.name.as_str(), call.args.len())) {
                Some(params) if params[arg] == OBS => Ok(()),
                Some(params) => Err(format!(
                    "`obs` is passed to `{}` as parameter `{}`: name that parameter `obs` so its reads can be checked",
                    call.name, params[arg]
                )),
                None => Err(format!(
                    "`obs` may only be passed to a function defined in the script, not to `{}`",
                    call.name
                )),
            }
        }
        _ => Err(misuse()),
    }
}

fn misuse() -> String {
    "`obs` may only be read as `obs.<name>` or passed on to a helper's `obs` parameter".into()
}

/// The variable names a registry expression reads, with their positions, in order.
pub(crate) fn expression_reads(ast: &AST) -> Vec<(String, LineCol)> {
    let mut out: Vec<(String, LineCol)> = Vec::new();
    ast.walk(&mut |path: &[ASTNode]| {
        if let Some(ASTNode::Expr(Expr::Variable(v, _, pos))) = path.last() {
            if !out.iter().any(|(n, _)| n == v.1.as_str()) {
                out.push((v.1.to_string(), line_col(*pos)));
            }
        }
        true
    });
    out
}

/// Whether the reward's body is "statements, then one map literal" with no early
/// `return`: such a reward can be evaluated without calling a function or building
/// a map (see `rhai_runtime`).
pub(crate) fn straight_line_body(body: &[&Stmt]) -> bool {
    let Some(Stmt::Expr(last)) = body.last().copied() else {
        return false;
    };
    if !matches!(**last, Expr::Map(..)) {
        return false;
    }
    let mut has_return = false;
    for stmt in body {
        stmt.walk(&mut Vec::new(), &mut |path: &[ASTNode]| {
            if matches!(path.last(), Some(ASTNode::Stmt(Stmt::Return(..)))) {
                has_return = true;
            }
            !has_return
        });
    }
    !has_return
}
