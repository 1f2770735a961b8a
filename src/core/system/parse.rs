//! The expression language of a model file: numbers, names, `+ - * / ^`,
//! the functions `abs min max sign sqrt exp sin cos` and a piecewise
//! `if(a < b, then, otherwise)`. Text is parsed into a syntax tree with
//! byte spans, so that every error can point at its place, and then
//! lowered into the shared [`Graph`].

use super::expr::{Cmp, Graph, Id, Op};
use std::ops::Range;

/// How deep an expression may nest before it is refused (far beyond what a
/// person writes; it keeps the recursive parser's stack small).
pub const MAX_DEPTH: usize = 200;

/// An error in one expression, at a byte range of its text.
#[derive(Debug, Clone, PartialEq)]
pub struct ExprError {
    pub span: Range<usize>,
    pub message: String,
}

fn error<T>(span: Range<usize>, message: impl Into<String>) -> Result<T, ExprError> {
    Err(ExprError {
        span,
        message: message.into(),
    })
}

/// The syntax tree of one expression.
#[derive(Debug, Clone, PartialEq)]
pub struct Ast {
    pub node: Node,
    pub span: Range<usize>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
    Pow,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Node {
    Num(f64),
    Name(String),
    Neg(Box<Ast>),
    Bin(BinOp, Box<Ast>, Box<Ast>),
    Call(String, Vec<Ast>),
    /// `if(a cmp b, then, otherwise)`, with `>`/`>=` already swapped.
    If {
        cmp: Cmp,
        a: Box<Ast>,
        b: Box<Ast>,
        then: Box<Ast>,
        otherwise: Box<Ast>,
    },
}

/// The functions of the language, with their argument counts.
pub const FUNCTIONS: [(&str, usize); 9] = [
    ("abs", 1),
    ("sign", 1),
    ("sqrt", 1),
    ("exp", 1),
    ("sin", 1),
    ("cos", 1),
    ("min", 2),
    ("max", 2),
    ("if", 3),
];

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64),
    Name(String),
    Sym(&'static str),
}

fn tokens(text: &str) -> Result<Vec<(Tok, Range<usize>)>, ExprError> {
    let bytes = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let c = bytes[i];
        let start = i;
        if c.is_ascii_whitespace() {
            i += 1;
            continue;
        }
        if c.is_ascii_digit() || (c == b'.' && bytes.get(i + 1).is_some_and(u8::is_ascii_digit)) {
            while i < bytes.len() && (bytes[i].is_ascii_digit() || bytes[i] == b'.') {
                i += 1;
            }
            if i < bytes.len() && (bytes[i] == b'e' || bytes[i] == b'E') {
                let mut j = i + 1;
                if j < bytes.len() && (bytes[j] == b'+' || bytes[j] == b'-') {
                    j += 1;
                }
                if j < bytes.len() && bytes[j].is_ascii_digit() {
                    i = j;
                    while i < bytes.len() && bytes[i].is_ascii_digit() {
                        i += 1;
                    }
                }
            }
            let s = &text[start..i];
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => out.push((Tok::Num(v), start..i)),
                _ => return error(start..i, format!("'{s}' is not a number")),
            }
            continue;
        }
        if c.is_ascii_alphabetic() || c == b'_' {
            while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_') {
                i += 1;
            }
            out.push((Tok::Name(text[start..i].to_string()), start..i));
            continue;
        }
        let two = text.get(i..i + 2);
        let sym = match (c, two) {
            (_, Some("<=")) => "<=",
            (_, Some(">=")) => ">=",
            (_, Some("**")) => "^",
            (b'+', _) => "+",
            (b'-', _) => "-",
            (b'*', _) => "*",
            (b'/', _) => "/",
            (b'^', _) => "^",
            (b'(', _) => "(",
            (b')', _) => ")",
            (b',', _) => ",",
            (b'<', _) => "<",
            (b'>', _) => ">",
            _ => {
                let ch = text[i..].chars().next().expect("i is inside the text");
                return error(i..i + ch.len_utf8(), format!("unexpected character '{ch}'"));
            }
        };
        i += if matches!(sym, "<=" | ">=") || two == Some("**") {
            2
        } else {
            1
        };
        out.push((Tok::Sym(sym), start..i));
    }
    Ok(out)
}

struct Parser<'a> {
    toks: Vec<(Tok, Range<usize>)>,
    at: usize,
    end: usize,
    depth: usize,
    text: &'a str,
}

impl Parser<'_> {
    fn peek(&self) -> Option<&Tok> {
        self.toks.get(self.at).map(|t| &t.0)
    }

    fn span(&self) -> Range<usize> {
        self.toks
            .get(self.at)
            .map(|t| t.1.clone())
            .unwrap_or(self.end..self.end)
    }

    fn eat(&mut self, sym: &'static str) -> bool {
        if self.peek() == Some(&Tok::Sym(sym)) {
            self.at += 1;
            true
        } else {
            false
        }
    }

    fn expect(&mut self, sym: &'static str, what: &str) -> Result<(), ExprError> {
        if self.eat(sym) {
            Ok(())
        } else {
            let found = self.found();
            error(self.span(), format!("expected {what}, found {found}"))
        }
    }

    fn found(&self) -> String {
        match self.toks.get(self.at) {
            None => "the end of the expression".into(),
            Some((_, s)) => format!("'{}'", &self.text[s.clone()]),
        }
    }

    fn deeper(&mut self, span: Range<usize>) -> Result<(), ExprError> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            return error(
                span,
                format!("the expression nests deeper than {MAX_DEPTH}"),
            );
        }
        Ok(())
    }

    /// sum := product (('+' | '-') product)*
    fn sum(&mut self) -> Result<Ast, ExprError> {
        let mut left = self.product()?;
        loop {
            let op = if self.eat("+") {
                BinOp::Add
            } else if self.eat("-") {
                BinOp::Sub
            } else {
                return Ok(left);
            };
            let right = self.product()?;
            left = bin(op, left, right);
        }
    }

    /// product := unary (('*' | '/') unary)*
    fn product(&mut self) -> Result<Ast, ExprError> {
        let mut left = self.unary()?;
        loop {
            let op = if self.eat("*") {
                BinOp::Mul
            } else if self.eat("/") {
                BinOp::Div
            } else {
                return Ok(left);
            };
            let right = self.unary()?;
            left = bin(op, left, right);
        }
    }

    /// unary := '-' unary | '+' unary | power
    fn unary(&mut self) -> Result<Ast, ExprError> {
        let start = self.span().start;
        if self.eat("-") || self.eat("+") {
            let negate = self.toks[self.at - 1].0 == Tok::Sym("-");
            self.deeper(start..start + 1)?;
            let inner = self.unary()?;
            self.depth -= 1;
            let span = start..inner.span.end;
            return Ok(if negate {
                Ast {
                    node: Node::Neg(Box::new(inner)),
                    span,
                }
            } else {
                inner
            });
        }
        self.power()
    }

    /// power := atom ('^' unary)?   (right-associative; -x^2 is -(x^2))
    fn power(&mut self) -> Result<Ast, ExprError> {
        let base = self.atom()?;
        if self.eat("^") {
            let start = self.span().start;
            self.deeper(start..start + 1)?;
            let exponent = self.unary()?;
            self.depth -= 1;
            return Ok(bin(BinOp::Pow, base, exponent));
        }
        Ok(base)
    }

    fn atom(&mut self) -> Result<Ast, ExprError> {
        let span = self.span();
        match self.peek().cloned() {
            Some(Tok::Num(v)) => {
                self.at += 1;
                Ok(Ast {
                    node: Node::Num(v),
                    span,
                })
            }
            Some(Tok::Name(name)) => {
                self.at += 1;
                if !self.eat("(") {
                    return Ok(Ast {
                        node: Node::Name(name),
                        span,
                    });
                }
                self.deeper(span.clone())?;
                let call = self.call(name, span)?;
                self.depth -= 1;
                Ok(call)
            }
            Some(Tok::Sym("(")) => {
                self.at += 1;
                self.deeper(span.clone())?;
                let inner = self.sum()?;
                self.depth -= 1;
                self.expect(")", "')'")?;
                Ok(inner)
            }
            _ => {
                let found = self.found();
                error(
                    span,
                    format!("expected a number, a name or '(', found {found}"),
                )
            }
        }
    }

    /// The arguments of `name(`, up to its ')'.
    fn call(&mut self, name: String, name_span: Range<usize>) -> Result<Ast, ExprError> {
        let Some(&(_, arity)) = FUNCTIONS.iter().find(|(f, _)| *f == name) else {
            let known: Vec<&str> = FUNCTIONS.iter().map(|f| f.0).collect();
            return error(
                name_span,
                format!(
                    "unknown function '{name}' (the functions are {})",
                    known.join(", ")
                ),
            );
        };
        let mut args = Vec::new();
        let mut cond = None;
        loop {
            let arg = self.sum()?;
            if name == "if" && args.is_empty() && cond.is_none() {
                let cmp = ["<", "<=", ">", ">="].into_iter().find(|s| self.eat(s));
                let Some(cmp) = cmp else {
                    let found = self.found();
                    return error(
                        self.span(),
                        format!(
                            "expected a comparison (<, <=, >, >=) in if's condition, found {found}"
                        ),
                    );
                };
                let right = self.sum()?;
                cond = Some((cmp, arg, right));
                args.push(None);
            } else {
                args.push(Some(arg));
            }
            if !self.eat(",") {
                break;
            }
        }
        let close = self.span();
        self.expect(")", "',' or ')'")?;
        let span = name_span.start..close.end;
        if args.len() != arity {
            return error(
                span,
                format!(
                    "{name} takes {arity} argument{}, given {}",
                    if arity == 1 { "" } else { "s" },
                    args.len()
                ),
            );
        }
        let mut args = args.into_iter().flatten();
        let node = if let Some((cmp, a, b)) = cond {
            let (cmp, a, b) = match cmp {
                "<" => (Cmp::Lt, a, b),
                "<=" => (Cmp::Le, a, b),
                ">" => (Cmp::Lt, b, a),
                _ => (Cmp::Le, b, a),
            };
            Node::If {
                cmp,
                a: Box::new(a),
                b: Box::new(b),
                then: Box::new(args.next().expect("if has three arguments")),
                otherwise: Box::new(args.next().expect("if has three arguments")),
            }
        } else {
            Node::Call(name, args.collect())
        };
        Ok(Ast { node, span })
    }
}

fn bin(op: BinOp, a: Ast, b: Ast) -> Ast {
    let span = a.span.start..b.span.end;
    Ast {
        node: Node::Bin(op, Box::new(a), Box::new(b)),
        span,
    }
}

/// Parses one expression.
pub fn parse(text: &str) -> Result<Ast, ExprError> {
    let mut p = Parser {
        toks: tokens(text)?,
        at: 0,
        end: text.len(),
        depth: 0,
        text,
    };
    if p.toks.is_empty() {
        return error(0..text.len(), "the expression is empty");
    }
    let ast = p.sum()?;
    if p.at < p.toks.len() {
        let found = p.found();
        return error(
            p.span(),
            format!("expected an operator or the end, found {found}"),
        );
    }
    Ok(ast)
}

impl Ast {
    /// Every name the expression reads, with its span (functions excluded).
    pub fn names(&self, out: &mut Vec<(String, Range<usize>)>) {
        match &self.node {
            Node::Num(_) => {}
            Node::Name(n) => out.push((n.clone(), self.span.clone())),
            Node::Neg(a) => a.names(out),
            Node::Bin(_, a, b) => {
                a.names(out);
                b.names(out);
            }
            Node::Call(_, args) => args.iter().for_each(|a| a.names(out)),
            Node::If {
                a,
                b,
                then,
                otherwise,
                ..
            } => {
                for e in [a, b, then, otherwise] {
                    e.names(out);
                }
            }
        }
    }

    /// The expression as a node of `graph`, each name looked up by
    /// `resolve` (which the caller has checked covers every name).
    pub fn lower(
        &self,
        graph: &mut Graph,
        resolve: &impl Fn(&str) -> Option<Id>,
    ) -> Result<Id, ExprError> {
        Ok(match &self.node {
            Node::Num(v) => graph.constant(*v),
            Node::Name(n) => match resolve(n) {
                Some(id) => id,
                None => return error(self.span.clone(), format!("unknown symbol '{n}'")),
            },
            Node::Neg(a) => {
                let a = a.lower(graph, resolve)?;
                graph.neg(a)
            }
            Node::Bin(op, a, b) => {
                let l = a.lower(graph, resolve)?;
                if *op == BinOp::Pow {
                    let n = b.lower(graph, resolve)?;
                    return match graph.value(n) {
                        Some(v) if v.fract() == 0.0 && v.abs() <= 64.0 => {
                            Ok(graph.make(Op::Powi(l, v as i32)))
                        }
                        _ => error(
                            b.span.clone(),
                            "an exponent must be a whole number from -64 to 64 (write sqrt or exp for others)",
                        ),
                    };
                }
                let r = b.lower(graph, resolve)?;
                match op {
                    BinOp::Add => graph.add(l, r),
                    BinOp::Sub => graph.sub(l, r),
                    BinOp::Mul => graph.mul(l, r),
                    BinOp::Div => {
                        if graph.value(r) == Some(0.0) {
                            return error(b.span.clone(), "division by zero");
                        }
                        graph.div(l, r)
                    }
                    BinOp::Pow => unreachable!("powers are lowered above"),
                }
            }
            Node::Call(name, args) => {
                let a = args
                    .iter()
                    .map(|a| a.lower(graph, resolve))
                    .collect::<Result<Vec<_>, _>>()?;
                let op = match name.as_str() {
                    "abs" => Op::Abs(a[0]),
                    "sign" => Op::Sign(a[0]),
                    "sqrt" => Op::Sqrt(a[0]),
                    "exp" => Op::Exp(a[0]),
                    "sin" => Op::Sin(a[0]),
                    "cos" => Op::Cos(a[0]),
                    "min" => Op::Min(a[0], a[1]),
                    "max" => Op::Max(a[0], a[1]),
                    _ => unreachable!("the parser knows only the language's functions"),
                };
                graph.make(op)
            }
            Node::If {
                cmp,
                a,
                b,
                then,
                otherwise,
            } => {
                let op = Op::Select {
                    cmp: *cmp,
                    a: a.lower(graph, resolve)?,
                    b: b.lower(graph, resolve)?,
                    then: then.lower(graph, resolve)?,
                    otherwise: otherwise.lower(graph, resolve)?,
                };
                graph.make(op)
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::system::expr::Var;

    fn value(text: &str, x: f64) -> f64 {
        let mut g = Graph::new();
        let ast = parse(text).unwrap();
        let xv = g.var(Var::State(0));
        let id = ast.lower(&mut g, &|n| (n == "x").then_some(xv)).unwrap();
        let mut out = [0.0];
        g.tape(&[id])
            .eval(0.0, &[x], &[], &mut Vec::new(), &mut out);
        out[0]
    }

    #[test]
    fn precedence_and_functions() {
        assert_eq!(value("1 + 2 * x ^ 2", 3.0), 19.0);
        assert_eq!(value("-x^2", 3.0), -9.0);
        assert_eq!(value("2^3^2", 0.0), 512.0);
        assert_eq!(value("x**-1", 4.0), 0.25);
        assert_eq!(value("max(x - 1, 0) + min(x + 1, 0)", -3.0), -2.0);
        assert_eq!(value("if(x > 1, 10, 20)", 2.0), 10.0);
        assert_eq!(value("if(x >= 1, 10, 20)", 1.0), 10.0);
        assert_eq!(value("if(x < 1, 10, 20)", 1.0), 20.0);
        assert_eq!(value("sign(x) * abs(x)", -2.5), -2.5);
        assert_eq!(value("1.5e1 / x", 3.0), 5.0);
    }

    #[test]
    fn errors_point_at_their_place() {
        let e = parse("1 + * 2").unwrap_err();
        assert_eq!(e.span, 4..5);
        let e = parse("foo(1)").unwrap_err();
        assert!(
            e.message.contains("unknown function 'foo'"),
            "{}",
            e.message
        );
        let e = parse("min(1)").unwrap_err();
        assert!(
            e.message.contains("min takes 2 arguments, given 1"),
            "{}",
            e.message
        );
        let deep = format!("{}1{}", "(".repeat(5000), ")".repeat(5000));
        let e = parse(&deep).unwrap_err();
        assert!(e.message.contains("nests deeper than 200"), "{}", e.message);
        let e = parse(&format!("{}1", "-".repeat(5000))).unwrap_err();
        assert!(e.message.contains("nests deeper"), "{}", e.message);
        let mut g = Graph::new();
        let e = parse("x / (2 - 2)")
            .unwrap()
            .lower(&mut g, &|_| Some(0))
            .unwrap_err();
        assert_eq!((e.message.as_str(), e.span), ("division by zero", 5..10));
    }
}
