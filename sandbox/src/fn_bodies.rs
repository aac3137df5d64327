//! The statements of a script function's body, taken from the parsed tree itself.
//!
//! Rhai keeps a function's body in a type it does not export, so the only way to its
//! statements is the AST walker, which hands out references into the tree but only
//! for the duration of a callback. A one-function copy of the AST
//! ([`AST::clone_functions_only`], then [`AST::retain_functions`]) shares the function
//! definition with the original (the library is copied, its definitions are reference
//! counted, not cloned), so walking the copy visits the original's nodes; the
//! statements at depth one are the body, in order. (`clone_functions_only_filtered`
//! would be shorter, but in Rhai 1.27 it copies every function when the copy starts
//! empty.)

use rhai::{ASTNode, Stmt, AST};

/// The body of the script function `name` with `arity` parameters, as references
/// into `ast`; `None` when `ast` does not hold exactly one such function.
pub(crate) fn function_body<'a>(ast: &'a AST, name: &str, arity: usize) -> Option<Vec<&'a Stmt>> {
    let mut one = ast.clone_functions_only();
    one.retain_functions(|_, _, n, a| n == name && a == arity);
    if one.iter_fn_def().count() != 1 {
        return None;
    }
    let mut found: Vec<*const Stmt> = Vec::new();
    one.walk(&mut |path: &[ASTNode]| {
        if let [ASTNode::Stmt(s)] = path {
            found.push(*s as *const Stmt);
        }
        true
    });
    // SAFETY: sound because
    // * each pointer was taken from a `&Stmt` the walker handed out, which points into
    //   the function definition `one` shares with `ast` (a reference-counted
    //   `Shared<ScriptFuncDef>`: copying and filtering the library copies the pointer,
    //   not the definition; the test below checks it), so the node is owned by `ast`
    //   too and outlives `one`;
    // * the references returned borrow `ast` for `'a`, during which `ast` cannot be
    //   mutated or dropped, and Rhai mutates a shared definition only through `&mut
    //   AST` (`shared_make_mut`), so the nodes neither move nor change while borrowed.
    Some(found.into_iter().map(|p| unsafe { &*p }).collect())
}

#[cfg(test)]
mod tests {
    use super::function_body;

    #[test]
    fn the_body_is_the_functions_own_statements_in_order() {
        let engine = rhai::Engine::new_raw();
        let ast = engine
            .compile("fn f(x) { let y = x + 1; y * 2 } fn g() { 3 } fn f(x, z) { x }")
            .unwrap();
        let body = function_body(&ast, "f", 1).unwrap();
        assert_eq!(body.len(), 2);
        assert!(matches!(body[0], rhai::Stmt::Var(..)));
        assert_eq!(function_body(&ast, "g", 0).unwrap().len(), 1);
        assert!(function_body(&ast, "h", 0).is_none());
        // The references point into `ast`'s own tree, not into a copy.
        let mut nodes: Vec<*const rhai::Stmt> = Vec::new();
        ast.walk(&mut |path: &[rhai::ASTNode]| {
            if let [rhai::ASTNode::Stmt(s)] = path {
                nodes.push(*s as *const rhai::Stmt);
            }
            true
        });
        assert!(body
            .iter()
            .all(|s| nodes.contains(&(*s as *const rhai::Stmt))));
    }
}
