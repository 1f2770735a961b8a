//! The expression graph of a model: every node made once (hash-consed), so
//! that common subexpressions are shared, with symbolic derivatives taken on
//! the graph itself, and a [`Tape`] that evaluates chosen roots in one pass
//! over any [`Scalar`] (f64, or dual numbers in the tests).

use std::collections::HashMap;

/// A node's index in its [`Graph`]. Children always have smaller indices
/// than their parents, so the nodes are in a topological order.
pub type Id = u32;

/// What the derivative is taken with respect to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Var {
    State(u16),
    Param(u16),
    Time,
}

/// The comparison of a piecewise `if(a < b, …)` (`>` and `>=` are written
/// with the operands swapped).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Cmp {
    Lt,
    Le,
}

impl Cmp {
    /// Whether `a cmp b`.
    pub fn holds(self, a: f64, b: f64) -> bool {
        match self {
            Cmp::Lt => a < b,
            Cmp::Le => a <= b,
        }
    }
}

/// One node of the graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Op {
    /// A constant, by its bits (so that nodes hash).
    Const(u64),
    Var(Var),
    Neg(Id),
    Add(Id, Id),
    Sub(Id, Id),
    Mul(Id, Id),
    Div(Id, Id),
    /// An integer power.
    Powi(Id, i32),
    Abs(Id),
    Sign(Id),
    Sqrt(Id),
    Exp(Id),
    Sin(Id),
    Cos(Id),
    Min(Id, Id),
    Max(Id, Id),
    /// (±a) b + (±c) with one rounding: a product and the sum or
    /// difference that is its only use, fused when a [`Tape`] is made
    /// (the model's own expressions never hold one).
    MulAdd {
        a: Id,
        b: Id,
        c: Id,
        neg_product: bool,
        neg_addend: bool,
    },
    /// `if(a cmp b, then, otherwise)`.
    Select {
        cmp: Cmp,
        a: Id,
        b: Id,
        then: Id,
        otherwise: Id,
    },
}

impl Op {
    /// The node's children, in order.
    pub fn children(&self) -> impl Iterator<Item = Id> {
        let (n, c) = match *self {
            Op::Const(_) | Op::Var(_) => (0, [0; 4]),
            Op::Neg(a)
            | Op::Powi(a, _)
            | Op::Abs(a)
            | Op::Sign(a)
            | Op::Sqrt(a)
            | Op::Exp(a)
            | Op::Sin(a)
            | Op::Cos(a) => (1, [a, 0, 0, 0]),
            Op::Add(a, b)
            | Op::Sub(a, b)
            | Op::Mul(a, b)
            | Op::Div(a, b)
            | Op::Min(a, b)
            | Op::Max(a, b) => (2, [a, b, 0, 0]),
            Op::MulAdd { a, b, c, .. } => (3, [a, b, c, 0]),
            Op::Select {
                a,
                b,
                then,
                otherwise,
                ..
            } => (4, [a, b, then, otherwise]),
        };
        c.into_iter().take(n)
    }
}

/// The lanes of a block that a tape's compiled code runs on (the CPU
/// kernel's blocks; `native` compiles for lanes and these blocks).
pub const BLOCK: usize = 64;

/// The numbers a compiled tape runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flavour {
    Lane32,
    Lane64,
    Block32,
    Block64,
}

impl Flavour {
    pub const ALL: [Flavour; 4] = [
        Flavour::Lane32,
        Flavour::Lane64,
        Flavour::Block32,
        Flavour::Block64,
    ];

    pub(crate) fn index(self) -> usize {
        self as usize
    }

    pub(crate) fn real(self) -> &'static str {
        match self {
            Flavour::Lane32 | Flavour::Block32 => "f32",
            Flavour::Lane64 | Flavour::Block64 => "f64",
        }
    }

    pub(crate) fn width(self) -> usize {
        match self {
            Flavour::Lane32 | Flavour::Lane64 => 1,
            Flavour::Block32 | Flavour::Block64 => BLOCK,
        }
    }

    pub(crate) fn tag(self) -> &'static str {
        match self {
            Flavour::Lane32 => "lane_f32",
            Flavour::Lane64 => "lane_f64",
            Flavour::Block32 => "block_f32",
            Flavour::Block64 => "block_f64",
        }
    }
}

/// The arithmetic a [`Tape`] needs of its numbers.
pub trait Scalar: Copy {
    /// Which compiled code evaluates a tape on this number, if any
    /// (machine floats, and blocks of [`BLOCK`] of them).
    const FLAVOUR: Option<Flavour> = None;
    fn constant(v: f64) -> Self;
    fn add(self, o: Self) -> Self;
    fn sub(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    fn div(self, o: Self) -> Self;
    /// self b + c with one rounding.
    fn mul_add(self, b: Self, c: Self) -> Self;
    fn neg(self) -> Self;
    fn powi(self, n: i32) -> Self;
    fn abs(self) -> Self;
    fn sign(self) -> Self;
    fn sqrt(self) -> Self;
    fn exp(self) -> Self;
    fn sin(self) -> Self;
    fn cos(self) -> Self;
    /// sin and cos as a block of lanes takes them: without a call per lane
    /// (the same to a few units in the last place).
    fn sin_lanes(self) -> Self {
        self.sin()
    }
    fn cos_lanes(self) -> Self {
        self.cos()
    }
    fn min(self, o: Self) -> Self;
    fn max(self, o: Self) -> Self;
    /// `then` where `self cmp o`, else `otherwise`.
    fn select(self, cmp: Cmp, o: Self, then: Self, otherwise: Self) -> Self;
}

use super::lane_math::powi;
pub use super::lane_math::{sign, sin_cos};

/// The model language on a machine float.
macro_rules! float_scalar {
    ($t:ty, $lane:expr) => {
        impl Scalar for $t {
            const FLAVOUR: Option<Flavour> = Some($lane);
            #[inline(always)]
            fn constant(v: f64) -> Self {
                v as $t
            }
            #[inline(always)]
            fn add(self, o: Self) -> Self {
                self + o
            }
            #[inline(always)]
            fn sub(self, o: Self) -> Self {
                self - o
            }
            #[inline(always)]
            fn mul(self, o: Self) -> Self {
                self * o
            }
            #[inline(always)]
            fn div(self, o: Self) -> Self {
                self / o
            }
            #[inline(always)]
            fn mul_add(self, b: Self, c: Self) -> Self {
                <$t>::mul_add(self, b, c)
            }
            #[inline(always)]
            fn neg(self) -> Self {
                -self
            }
            #[inline(always)]
            fn powi(self, n: i32) -> Self {
                powi(self, n, 1.0)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            #[inline(always)]
            fn sign(self) -> Self {
                sign(self as f64) as $t
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn exp(self) -> Self {
                <$t>::exp(self)
            }
            #[inline(always)]
            fn sin(self) -> Self {
                <$t>::sin(self)
            }
            #[inline(always)]
            fn cos(self) -> Self {
                <$t>::cos(self)
            }
            #[inline(always)]
            fn sin_lanes(self) -> Self {
                sin_cos(self as f64).0 as $t
            }
            #[inline(always)]
            fn cos_lanes(self) -> Self {
                sin_cos(self as f64).1 as $t
            }
            #[inline(always)]
            fn min(self, o: Self) -> Self {
                <$t>::min(self, o)
            }
            #[inline(always)]
            fn max(self, o: Self) -> Self {
                <$t>::max(self, o)
            }
            #[inline(always)]
            fn select(self, cmp: Cmp, o: Self, then: Self, otherwise: Self) -> Self {
                if cmp.holds(self as f64, o as f64) {
                    then
                } else {
                    otherwise
                }
            }
        }
    };
}
float_scalar!(f32, Flavour::Lane32);
float_scalar!(f64, Flavour::Lane64);

/// A block of lanes, each operation applied lane by lane: a tape run on
/// blocks pays its dispatch once for all of them, and each operation's
/// loop vectorises.
/// `f` on every lane of a block, in place (a plain loop, which
/// vectorises where `std::array::from_fn` need not).
#[inline(always)]
fn lanes<T: Copy, const L: usize>(mut a: [T; L], f: impl Fn(T) -> T) -> [T; L] {
    for v in a.iter_mut() {
        *v = f(*v);
    }
    a
}

/// `f` on every pair of lanes of two blocks, in place.
#[inline(always)]
fn lanes2<T: Copy, const L: usize>(mut a: [T; L], b: [T; L], f: impl Fn(T, T) -> T) -> [T; L] {
    for (v, w) in a.iter_mut().zip(b) {
        *v = f(*v, w);
    }
    a
}

impl<T: Scalar, const L: usize> Scalar for [T; L] {
    const FLAVOUR: Option<Flavour> = match T::FLAVOUR {
        Some(Flavour::Lane32) if L == BLOCK => Some(Flavour::Block32),
        Some(Flavour::Lane64) if L == BLOCK => Some(Flavour::Block64),
        _ => None,
    };
    #[inline(always)]
    fn constant(v: f64) -> Self {
        [T::constant(v); L]
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        lanes2(self, o, |a, b| a.add(b))
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        lanes2(self, o, |a, b| a.sub(b))
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        lanes2(self, o, |a, b| a.mul(b))
    }
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        lanes2(self, o, |a, b| a.div(b))
    }
    #[inline(always)]
    fn mul_add(mut self, b: Self, c: Self) -> Self {
        for ((v, b), c) in self.iter_mut().zip(b).zip(c) {
            *v = v.mul_add(b, c);
        }
        self
    }
    #[inline(always)]
    fn neg(self) -> Self {
        lanes(self, |a| a.neg())
    }
    #[inline(always)]
    fn powi(self, n: i32) -> Self {
        // By squaring on the whole block, the same multiplications in the
        // same order as one lane's `powi`.
        let (mut acc, mut base, mut m) = (Self::constant(1.0), self, n.unsigned_abs());
        while m > 0 {
            if m & 1 == 1 {
                acc = acc.mul(base);
            }
            base = base.mul(base);
            m >>= 1;
        }
        if n < 0 {
            Self::constant(1.0).div(acc)
        } else {
            acc
        }
    }
    #[inline(always)]
    fn abs(self) -> Self {
        lanes(self, |a| a.abs())
    }
    #[inline(always)]
    fn sign(self) -> Self {
        lanes(self, |a| a.sign())
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        lanes(self, |a| a.sqrt())
    }
    #[inline(always)]
    fn exp(self) -> Self {
        lanes(self, |a| a.exp())
    }
    #[inline(always)]
    fn sin(self) -> Self {
        lanes(self, |a| a.sin_lanes())
    }
    #[inline(always)]
    fn cos(self) -> Self {
        lanes(self, |a| a.cos_lanes())
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        lanes2(self, o, |a, b| a.min(b))
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        lanes2(self, o, |a, b| a.max(b))
    }
    #[inline(always)]
    fn select(self, cmp: Cmp, o: Self, then: Self, otherwise: Self) -> Self {
        {
            let mut out = otherwise;
            for l in 0..L {
                out[l] = self[l].select(cmp, o[l], then[l], otherwise[l]);
            }
            out
        }
    }
}

/// The graph: nodes in creation order, each made once.
#[derive(Debug, Clone, Default)]
pub struct Graph {
    nodes: Vec<Op>,
    made: HashMap<Op, Id>,
}

impl Graph {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn op(&self, id: Id) -> Op {
        self.nodes[id as usize]
    }

    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// The constant a node is, if it is one.
    pub fn value(&self, id: Id) -> Option<f64> {
        match self.op(id) {
            Op::Const(bits) => Some(f64::from_bits(bits)),
            _ => None,
        }
    }

    fn intern(&mut self, op: Op) -> Id {
        if let Some(&id) = self.made.get(&op) {
            return id;
        }
        let id = self.nodes.len() as Id;
        self.nodes.push(op);
        self.made.insert(op, id);
        id
    }

    /// A node, with constants folded and the identities x + 0, x * 1,
    /// x * 0, x / 1, --x applied (so that derivatives stay small).
    pub fn make(&mut self, op: Op) -> Id {
        let all_const = op.children().all(|c| self.value(c).is_some());
        if all_const && !matches!(op, Op::Const(_) | Op::Var(_)) {
            let v = self.fold(op);
            return self.constant(v);
        }
        let is = |g: &Graph, id: Id, v: f64| g.value(id) == Some(v);
        match op {
            Op::Add(a, b) if is(self, b, 0.0) => a,
            Op::Add(a, b) if is(self, a, 0.0) => b,
            Op::Sub(a, b) if is(self, b, 0.0) => a,
            Op::Sub(a, b) if is(self, a, 0.0) => self.make(Op::Neg(b)),
            Op::Mul(a, b) if is(self, a, 0.0) || is(self, b, 0.0) => self.constant(0.0),
            Op::Mul(a, b) if is(self, b, 1.0) => a,
            Op::Mul(a, b) if is(self, a, 1.0) => b,
            Op::Mul(a, b) if is(self, a, -1.0) => self.make(Op::Neg(b)),
            Op::Div(a, b) if is(self, b, 1.0) => a,
            Op::Div(a, _) if is(self, a, 0.0) => a,
            Op::Neg(a) => match self.op(a) {
                Op::Neg(inner) => inner,
                _ => self.intern(op),
            },
            Op::Powi(a, 1) => a,
            Op::Powi(_, 0) => self.constant(1.0),
            Op::Select {
                then, otherwise, ..
            } if then == otherwise => then,
            _ => self.intern(op),
        }
    }

    /// The value of an operation on constant children.
    fn fold(&self, op: Op) -> f64 {
        let v = |id: Id| self.value(id).expect("folded nodes have constant children");
        eval_op::<f64, false>(op, v, |_| unreachable!("a constant node has no variables"))
    }

    pub fn constant(&mut self, v: f64) -> Id {
        // -0 and 0 are one constant: the derivative rules compare with 0.
        let v = if v == 0.0 { 0.0 } else { v };
        self.intern(Op::Const(v.to_bits()))
    }

    pub fn var(&mut self, v: Var) -> Id {
        self.intern(Op::Var(v))
    }

    pub fn add(&mut self, a: Id, b: Id) -> Id {
        self.make(Op::Add(a, b))
    }
    pub fn sub(&mut self, a: Id, b: Id) -> Id {
        self.make(Op::Sub(a, b))
    }
    pub fn mul(&mut self, a: Id, b: Id) -> Id {
        self.make(Op::Mul(a, b))
    }
    pub fn div(&mut self, a: Id, b: Id) -> Id {
        self.make(Op::Div(a, b))
    }
    pub fn neg(&mut self, a: Id) -> Id {
        self.make(Op::Neg(a))
    }

    /// The sum of a list (0 for none).
    pub fn sum(&mut self, terms: impl IntoIterator<Item = Id>) -> Id {
        let zero = self.constant(0.0);
        terms.into_iter().fold(zero, |acc, t| self.add(acc, t))
    }

    /// The derivative of `root` with respect to `var`, as a node of the
    /// same graph. At the kinks of `abs`, `min`, `max` and `if` it is the
    /// derivative of the piece the expression itself takes there.
    pub fn derivative(&mut self, root: Id, var: Var) -> Id {
        let mut memo = HashMap::new();
        self.derive(root, var, &mut memo)
    }

    fn derive(&mut self, id: Id, var: Var, memo: &mut HashMap<Id, Id>) -> Id {
        if let Some(&d) = memo.get(&id) {
            return d;
        }
        // The graph is a DAG in topological order: derive the children
        // first, iteratively, so that deep expressions cannot overflow the
        // stack.
        let mut order = Vec::new();
        let mut stack = vec![id];
        let mut seen = std::collections::HashSet::new();
        while let Some(n) = stack.pop() {
            if memo.contains_key(&n) || !seen.insert(n) {
                continue;
            }
            order.push(n);
            stack.extend(self.op(n).children());
        }
        order.sort_unstable();
        for n in order {
            let d = self.derive_node(n, var, memo);
            memo.insert(n, d);
        }
        memo[&id]
    }

    fn derive_node(&mut self, id: Id, var: Var, memo: &HashMap<Id, Id>) -> Id {
        let d = |c: Id| memo[&c];
        let zero = self.constant(0.0);
        match self.op(id) {
            Op::Const(_) => zero,
            Op::Var(v) => self.constant(if v == var { 1.0 } else { 0.0 }),
            Op::Neg(a) => self.neg(d(a)),
            Op::Add(a, b) => self.add(d(a), d(b)),
            Op::Sub(a, b) => self.sub(d(a), d(b)),
            Op::Mul(a, b) => {
                let l = self.mul(d(a), b);
                let r = self.mul(a, d(b));
                self.add(l, r)
            }
            Op::MulAdd { .. } => unreachable!("a graph holds no fused node: only its tapes do"),
            Op::Div(a, b) => {
                // (a' b - a b') / b^2, written as a'/b - (a/b) b'/b.
                let q = self.div(d(a), b);
                let ab = self.div(id, b);
                let r = self.mul(ab, d(b));
                self.sub(q, r)
            }
            Op::Powi(a, n) => {
                let lower = self.make(Op::Powi(a, n - 1));
                let nn = self.constant(n as f64);
                let f = self.mul(nn, lower);
                self.mul(f, d(a))
            }
            Op::Abs(a) => {
                let s = self.make(Op::Sign(a));
                self.mul(s, d(a))
            }
            Op::Sign(_) => zero,
            Op::Sqrt(a) => {
                let two = self.constant(2.0);
                let den = self.mul(two, id);
                self.div(d(a), den)
            }
            Op::Exp(a) => self.mul(id, d(a)),
            Op::Sin(a) => {
                let c = self.make(Op::Cos(a));
                self.mul(c, d(a))
            }
            Op::Cos(a) => {
                let s = self.make(Op::Sin(a));
                let m = self.mul(s, d(a));
                self.neg(m)
            }
            Op::Min(a, b) => self.make(Op::Select {
                cmp: Cmp::Le,
                a,
                b,
                then: d(a),
                otherwise: d(b),
            }),
            Op::Max(a, b) => self.make(Op::Select {
                cmp: Cmp::Le,
                a: b,
                b: a,
                then: d(a),
                otherwise: d(b),
            }),
            Op::Select {
                cmp,
                a,
                b,
                then,
                otherwise,
            } => self.make(Op::Select {
                cmp,
                a,
                b,
                then: d(then),
                otherwise: d(otherwise),
            }),
        }
    }

    /// `root` as it is on the side of Σ where h (the node `h`) has the sign
    /// of `side`: every `sign(±h)` and `if(h cmp 0, …)` (or `0 cmp h`)
    /// replaced by its value there, so that a field written with the sign
    /// of the switching function, such as a friction law, is its side's
    /// own up to Σ itself, where K₋ and K₊ are measured. `abs(h)` is left
    /// as it is: it is continuous at Σ, and a side's smooth extension
    /// beyond Σ (|v| as v) may have poles there (α/(1 + γ|v|)) that a
    /// step's stages could meet.
    pub fn on_side(&mut self, root: Id, h: Id, side: f64) -> Id {
        let mut map: HashMap<Id, Id> = HashMap::new();
        let neg_h = self.made.get(&Op::Neg(h)).copied();
        let sign_of = |g: &Graph, a: Id| {
            if a == h {
                Some(side)
            } else if Some(a) == neg_h {
                Some(-side)
            } else {
                let _ = g;
                None
            }
        };
        for n in self.reachable(&[root]) {
            let op = remap(self.op(n), |c| map[&c]);
            let new = match op {
                Op::Sign(a) if sign_of(self, a).is_some() => {
                    self.constant(sign_of(self, a).expect("checked"))
                }
                Op::Select {
                    cmp,
                    a,
                    b,
                    then,
                    otherwise,
                } if (sign_of(self, a).is_some() && self.value(b) == Some(0.0))
                    || (self.value(a) == Some(0.0) && sign_of(self, b).is_some()) =>
                {
                    let (va, vb) = (
                        sign_of(self, a).unwrap_or(0.0),
                        sign_of(self, b).unwrap_or(0.0),
                    );
                    if cmp.holds(va, vb) {
                        then
                    } else {
                        otherwise
                    }
                }
                _ => self.make(op),
            };
            map.insert(n, new);
        }
        map[&root]
    }

    /// Whether `root` depends on `var`.
    pub fn depends_on(&self, root: Id, var: Var) -> bool {
        self.reachable(&[root])
            .iter()
            .any(|&n| self.op(n) == Op::Var(var))
    }

    /// The nodes the roots need, in topological order.
    pub fn reachable(&self, roots: &[Id]) -> Vec<Id> {
        let mut keep = vec![false; self.nodes.len()];
        let mut stack: Vec<Id> = roots.to_vec();
        while let Some(n) = stack.pop() {
            if !std::mem::replace(&mut keep[n as usize], true) {
                stack.extend(self.op(n).children());
            }
        }
        (0..self.nodes.len() as Id)
            .filter(|&n| keep[n as usize])
            .collect()
    }

    /// A tape that evaluates `roots`: first the nodes that depend on the
    /// parameters alone (a run evaluates them once, with
    /// [`Tape::eval_fixed`]), then those that move with t and x.
    ///
    /// A product whose only use is a sum or difference computed with it
    /// (both fixed, or both moving) is fused into it, [`Op::MulAdd`]: one
    /// rounding instead of two, and one instruction on CPUs with FMA.
    pub fn tape(&self, roots: &[Id]) -> Tape {
        let nodes = self.reachable(roots);
        let mut moves = vec![false; self.nodes.len()];
        let mut uses = vec![0u32; self.nodes.len()];
        for &n in &nodes {
            let op = self.op(n);
            moves[n as usize] = matches!(op, Op::Var(Var::State(_) | Var::Time))
                || op.children().any(|c| moves[c as usize]);
            for c in op.children() {
                uses[c as usize] += 1;
            }
        }
        for &r in roots {
            uses[r as usize] += 1;
        }
        // The fused sums, and the products they took in.
        let mut fused: HashMap<Id, Op> = HashMap::new();
        let mut taken = vec![false; self.nodes.len()];
        for &n in &nodes {
            let product = |m: Id| match self.op(m) {
                Op::Mul(a, b)
                    if uses[m as usize] == 1 && moves[m as usize] == moves[n as usize] =>
                {
                    Some((a, b))
                }
                _ => None,
            };
            let (m, (a, b), c, neg_product, neg_addend) = match self.op(n) {
                Op::Add(x, y) => match (product(x), product(y)) {
                    (Some(ab), _) => (x, ab, y, false, false),
                    (None, Some(ab)) => (y, ab, x, false, false),
                    _ => continue,
                },
                Op::Sub(x, y) => match (product(x), product(y)) {
                    (Some(ab), _) => (x, ab, y, false, true),
                    (None, Some(ab)) => (y, ab, x, true, false),
                    _ => continue,
                },
                _ => continue,
            };
            taken[m as usize] = true;
            let op = Op::MulAdd {
                a,
                b,
                c,
                neg_product,
                neg_addend,
            };
            fused.insert(n, op);
        }
        let (fixed, moving): (Vec<Id>, Vec<Id>) = nodes
            .iter()
            .filter(|&&n| !taken[n as usize])
            .partition(|&&n| !moves[n as usize]);
        let mut slot = HashMap::with_capacity(nodes.len());
        let mut ops = Vec::with_capacity(nodes.len());
        for (k, &n) in fixed.iter().chain(&moving).enumerate() {
            slot.insert(n, k as Id);
            let op = fused.get(&n).copied().unwrap_or(self.op(n));
            ops.push(remap(op, |c| slot[&c]));
        }
        Tape {
            outputs: roots.iter().map(|r| slot[r]).collect(),
            ops,
            split: fixed.len(),
        }
    }
}

/// An operation with its children renamed.
fn remap(op: Op, f: impl Fn(Id) -> Id) -> Op {
    match op {
        Op::Const(_) | Op::Var(_) => op,
        Op::Neg(a) => Op::Neg(f(a)),
        Op::Add(a, b) => Op::Add(f(a), f(b)),
        Op::Sub(a, b) => Op::Sub(f(a), f(b)),
        Op::Mul(a, b) => Op::Mul(f(a), f(b)),
        Op::Div(a, b) => Op::Div(f(a), f(b)),
        Op::Powi(a, n) => Op::Powi(f(a), n),
        Op::Abs(a) => Op::Abs(f(a)),
        Op::Sign(a) => Op::Sign(f(a)),
        Op::Sqrt(a) => Op::Sqrt(f(a)),
        Op::Exp(a) => Op::Exp(f(a)),
        Op::Sin(a) => Op::Sin(f(a)),
        Op::Cos(a) => Op::Cos(f(a)),
        Op::Min(a, b) => Op::Min(f(a), f(b)),
        Op::Max(a, b) => Op::Max(f(a), f(b)),
        Op::MulAdd {
            a,
            b,
            c,
            neg_product,
            neg_addend,
        } => Op::MulAdd {
            a: f(a),
            b: f(b),
            c: f(c),
            neg_product,
            neg_addend,
        },
        Op::Select {
            cmp,
            a,
            b,
            then,
            otherwise,
        } => Op::Select {
            cmp,
            a: f(a),
            b: f(b),
            then: f(then),
            otherwise: f(otherwise),
        },
    }
}

/// One operation on scalar values: the one definition of what each node
/// computes, shared by constant folding and the tape. With `LANES`, sin
/// and cos are taken as a block of lanes takes them, on every number (a
/// lone lane included).
#[inline(always)]
fn eval_op<T: Scalar, const LANES: bool>(op: Op, v: impl Fn(Id) -> T, var: impl Fn(Var) -> T) -> T {
    match op {
        Op::Const(bits) => T::constant(f64::from_bits(bits)),
        Op::Var(x) => var(x),
        Op::Neg(a) => v(a).neg(),
        Op::Add(a, b) => v(a).add(v(b)),
        Op::Sub(a, b) => v(a).sub(v(b)),
        Op::Mul(a, b) => v(a).mul(v(b)),
        Op::Div(a, b) => v(a).div(v(b)),
        Op::Powi(a, n) => v(a).powi(n),
        Op::Abs(a) => v(a).abs(),
        Op::Sign(a) => v(a).sign(),
        Op::Sqrt(a) => v(a).sqrt(),
        Op::Exp(a) => v(a).exp(),
        Op::Sin(a) if LANES => v(a).sin_lanes(),
        Op::Cos(a) if LANES => v(a).cos_lanes(),
        Op::Sin(a) => v(a).sin(),
        Op::Cos(a) => v(a).cos(),
        Op::Min(a, b) => v(a).min(v(b)),
        Op::Max(a, b) => v(a).max(v(b)),
        Op::MulAdd {
            a,
            b,
            c,
            neg_product,
            neg_addend,
        } => {
            let a = if neg_product { v(a).neg() } else { v(a) };
            let c = if neg_addend { v(c).neg() } else { v(c) };
            a.mul_add(v(b), c)
        }
        Op::Select {
            cmp,
            a,
            b,
            then,
            otherwise,
        } => v(a).select(cmp, v(b), v(then), v(otherwise)),
    }
}

/// What [`Tape::flops`] counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Flops {
    /// Additions, subtractions, multiplications and divisions.
    pub arithmetic: u64,
    /// Square roots, exponentials, sines and cosines.
    pub special: u64,
}

/// A straight-line program for some roots of a graph: one slot a node,
/// the nodes that depend on the parameters alone first.
#[derive(Debug, Clone)]
pub struct Tape {
    ops: Vec<Op>,
    outputs: Vec<Id>,
    /// Where the nodes that move with t or x begin.
    split: usize,
}

impl Tape {
    /// How many values it gives.
    pub fn outputs(&self) -> usize {
        self.outputs.len()
    }

    /// How many operations it runs, and how many of them move with t or x.
    pub fn len(&self) -> usize {
        self.ops.len()
    }

    pub fn moving(&self) -> usize {
        self.ops.len() - self.split
    }

    /// The operations, slot by slot (each reads earlier slots).
    pub(crate) fn ops(&self) -> &[Op] {
        &self.ops
    }

    /// The slots of the values it gives.
    pub(crate) fn output_slots(&self) -> &[Id] {
        &self.outputs
    }

    /// The floating-point operations that computing the outputs `roots`
    /// (indices into the outputs) takes once the fixed slots are known:
    /// the moving operations they depend on, an addition, subtraction,
    /// multiplication or division one each, an integer power its
    /// multiplications (and a division where negative). Negation, `abs`,
    /// `sign`, `min`, `max` and `if` are not counted; square roots,
    /// exponentials and sines are counted apart, in `special`.
    pub fn flops(&self, roots: impl IntoIterator<Item = usize>) -> Flops {
        let mut needed = vec![false; self.ops.len()];
        for r in roots {
            needed[self.outputs[r] as usize] = true;
        }
        let mut count = Flops::default();
        for k in (self.split..self.ops.len()).rev() {
            if !needed[k] {
                continue;
            }
            let op = &self.ops[k];
            for c in op.children() {
                needed[c as usize] = true;
            }
            match *op {
                Op::Add(..) | Op::Sub(..) | Op::Mul(..) | Op::Div(..) => count.arithmetic += 1,
                Op::MulAdd { .. } => count.arithmetic += 2,
                Op::Powi(_, n) => {
                    count.arithmetic +=
                        u64::from(n.unsigned_abs().saturating_sub(1)) + u64::from(n < 0)
                }
                Op::Sqrt(_) | Op::Exp(_) | Op::Sin(_) | Op::Cos(_) => count.special += 1,
                _ => {}
            }
        }
        count
    }

    /// Where the slots that move with t or x begin.
    pub(crate) fn split(&self) -> usize {
        self.split
    }

    pub fn is_empty(&self) -> bool {
        self.ops.is_empty()
    }

    #[inline(always)]
    fn run<T: Scalar, const LANES: bool>(
        &self,
        range: std::ops::Range<usize>,
        t: T,
        x: &[T],
        p: &[T],
        slots: &mut [T],
    ) {
        for k in range {
            let value = eval_op::<T, LANES>(
                self.ops[k],
                |c| slots[c as usize],
                |var| match var {
                    Var::State(i) => x[i as usize],
                    Var::Param(i) => p[i as usize],
                    Var::Time => t,
                },
            );
            slots[k] = value;
        }
    }

    /// Evaluates the nodes that depend on the parameters alone into
    /// `slots`, for [`Tape::eval_moving`] to reuse.
    pub fn eval_fixed<T: Scalar>(&self, p: &[T], slots: &mut Vec<T>) {
        self.fixed_in::<T, false>(p, slots);
    }

    fn fixed_in<T: Scalar, const LANES: bool>(&self, p: &[T], slots: &mut Vec<T>) {
        slots.clear();
        slots.resize(self.ops.len(), T::constant(0.0));
        let none = T::constant(0.0);
        self.run::<T, LANES>(0..self.split, none, &[], p, slots);
    }

    /// Evaluates the roots at (t, x), given `slots` from
    /// [`Tape::eval_fixed`] at the same parameters.
    #[inline(always)]
    pub fn eval_moving<T: Scalar>(&self, t: T, x: &[T], slots: &mut [T], out: &mut [T]) {
        self.moving_in::<T, false>(t, x, slots, out);
    }

    #[inline(always)]
    fn moving_in<T: Scalar, const LANES: bool>(
        &self,
        t: T,
        x: &[T],
        slots: &mut [T],
        out: &mut [T],
    ) {
        self.run::<T, LANES>(self.split..self.ops.len(), t, x, &[], slots);
        for (o, &k) in out.iter_mut().zip(&self.outputs) {
            *o = slots[k as usize];
        }
    }

    /// [`Tape::eval_fixed`] and [`Tape::eval_moving`] as the ensemble takes
    /// them: sin and cos as on a block of lanes ([`Scalar::sin_lanes`]) on
    /// every number, so that a lane stepped alone computes what it would
    /// have computed in its block, bit for bit.
    pub fn eval_fixed_lanes<T: Scalar>(&self, p: &[T], slots: &mut Vec<T>) {
        self.fixed_in::<T, true>(p, slots);
    }

    #[inline(always)]
    pub fn eval_moving_lanes<T: Scalar>(&self, t: T, x: &[T], slots: &mut [T], out: &mut [T]) {
        self.moving_in::<T, true>(t, x, slots, out);
    }

    /// Evaluates the roots at (t, x, p) into `out`, with `slots` as scratch.
    pub fn eval<T: Scalar>(&self, t: T, x: &[T], p: &[T], slots: &mut Vec<T>, out: &mut [T]) {
        self.eval_fixed(p, slots);
        self.eval_moving(t, x, slots, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_sin_and_cos_match_the_library() {
        for k in -4000..4000 {
            let x = k as f64 * 0.0137 + 1e-3;
            let (s, c) = sin_cos(x);
            assert!(
                (s - x.sin()).abs() < 4e-16 && (c - x.cos()).abs() < 4e-16,
                "{x}: {s} {c}"
            );
        }
        let big = 2.0e5 + 0.3;
        assert!((sin_cos(big).0 - big.sin()).abs() < 1e-13);
    }

    #[test]
    fn the_quadrant_from_the_mantissa_is_the_rounded_multiples() {
        // sin_cos reads k mod 4 from the shifted sum's bits: the same as
        // rounding x 2/π to an integer and taking it mod 4, on both signs
        // and up to |x| = 1e15.
        let mut x = 1e-3f64;
        while x < 1e15 {
            for v in [x, -x, x * 1.000_001, -x * 0.999_999] {
                let k = (v * std::f64::consts::FRAC_2_PI).round_ties_even() as i64;
                let (s, c) = sin_cos(v);
                let (sk, ck) = [(0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0)][(k & 3) as usize];
                // The quadrant's signs: sin and cos near the quadrant's
                // centre have the sign of its axis.
                if sk != 0.0 {
                    assert_eq!(s.signum(), sk, "{v}");
                } else {
                    assert_eq!(c.signum(), ck, "{v}");
                }
            }
            x *= 1.37;
        }
    }

    #[test]
    fn nodes_are_shared_and_constants_fold() {
        let mut g = Graph::new();
        let x = g.var(Var::State(0));
        let two = g.constant(2.0);
        let a = g.mul(two, x);
        let b = g.mul(two, x);
        assert_eq!(a, b);
        let three = g.constant(3.0);
        let six = g.mul(two, three);
        assert_eq!(g.value(six), Some(6.0));
        let zero = g.constant(0.0);
        assert_eq!(g.add(x, zero), x);
        assert_eq!(g.value(g.clone().mul(x, zero)), Some(0.0));
    }

    /// A product whose only use is a sum or a difference becomes one fused
    /// operation, rounded once (the value of `f64::mul_add`, with the
    /// signs of `a b − c` and `c − a b`); a product used twice, or one
    /// of the parameters alone under a sum that moves, is kept.
    #[test]
    fn a_tape_fuses_a_product_into_its_only_sum() {
        let mut g = Graph::new();
        let x = g.var(Var::State(0));
        let y = g.var(Var::State(1));
        let k = g.var(Var::Param(0));
        let xy = g.mul(x, y);
        let sum = g.add(xy, k);
        let yx = g.mul(y, y);
        let diff = g.sub(yx, x);
        let xk = g.mul(x, k);
        let back = g.sub(y, xk);
        let kk = g.mul(k, k);
        let fixed_product = g.add(kk, x);
        let roots = [sum, diff, back, fixed_product, xy];
        let tape = g.tape(&roots[..4]);
        let fused = |t: &Tape| {
            t.ops()
                .iter()
                .filter(|op| matches!(op, Op::MulAdd { .. }))
                .count()
        };
        assert_eq!(fused(&tape), 3, "{:?}", tape.ops());
        // 1 + 2^-30 squared: the fused sum keeps the 2^-60 the unfused one rounds away.
        let (xv, yv, kv) = (1.0 + 2f64.powi(-30), 1.0 + 2f64.powi(-30), -1.0);
        let mut out = [0.0; 4];
        tape.eval(0.0, &[xv, yv], &[kv], &mut Vec::new(), &mut out);
        assert_eq!(out[0], xv.mul_add(yv, kv));
        assert_ne!(out[0], xv * yv + kv);
        assert_eq!(out[1], yv.mul_add(yv, -xv));
        assert_eq!(out[2], (-xv).mul_add(kv, yv));
        assert_eq!(out[3], kv * kv + xv);
        // The product is an output itself: it is kept, and nothing fuses it.
        let both = g.tape(&[sum, xy]);
        assert_eq!(fused(&both), 0);
    }

    #[test]
    fn derivatives_of_a_product_and_a_quotient() {
        let mut g = Graph::new();
        let x = g.var(Var::State(0));
        let y = g.var(Var::State(1));
        let xy = g.mul(x, y);
        let q = g.div(xy, y);
        let s = g.make(Op::Sin(q));
        let d = g.derivative(s, Var::State(0));
        let tape = g.tape(&[d]);
        let mut out = [0.0];
        tape.eval(0.0, &[0.7, 1.9], &[], &mut Vec::new(), &mut out);
        assert!((out[0] - 0.7f64.cos()).abs() < 1e-15, "{}", out[0]);
    }
}
