//! The field table: per-instance records (model coefficients, lane state,
//! tallies, detector and record rings) are declared once, and everything
//! that needs their layout walks them through `Fields::visit`. The wgpu
//! backend packs and unpacks its storage buffers with such walks, and
//! `ensemble::layout` generates the WGSL structs and their load and store
//! functions from the same walk, so no layout is ever written twice.

use crate::core::real::Real;

/// One visit per field, in table order.
pub(crate) trait Visit<R> {
    fn real(&mut self, name: &'static str, v: &mut R);
    fn count(&mut self, name: &'static str, v: &mut u32);
    fn flag(&mut self, name: &'static str, v: &mut bool);
    /// Three reals that the shader sees as one `vec3<real>`.
    fn vec3(&mut self, name: &'static str, v: &mut [R; 3]);
    /// A ring of reals that stays in storage (read and written by index).
    fn ring(&mut self, name: &'static str, v: &mut [R]);
}

/// A record that can be walked field by field; `l` picks the lane of a
/// block (0 for a single instance).
pub(crate) trait Fields<R> {
    fn visit(&mut self, l: usize, v: &mut impl Visit<R>);
}

#[doc(hidden)]
#[macro_export]
macro_rules! lane_type {
    (real, $r:ident) => {
        $r
    };
    (count, $r:ident) => {
        u32
    };
    (flag, $r:ident) => {
        bool
    };
}

#[doc(hidden)]
#[macro_export]
macro_rules! visit_field {
    (real, $v:expr, $name:expr, $x:expr) => {
        $v.real($name, $x)
    };
    (count, $v:expr, $name:expr, $x:expr) => {
        $v.count($name, $x)
    };
    (flag, $v:expr, $name:expr, $x:expr) => {
        $v.flag($name, $x)
    };
}

/// Declares a record kept for a block of `L` lanes as structure-of-arrays
/// (every field an array over the lanes, so lane loops vectorise), with
/// each field's kind (`real`, `count` or `flag`) and initial value; the
/// same record with `L = 1` serves one instance.
#[macro_export]
macro_rules! lane_fields {
    (
        $(#[$meta:meta])*
        pub(crate) struct $name:ident {
            $( $(#[$fmeta:meta])* $field:ident : $kind:ident = $init:expr ),* $(,)?
        }
    ) => {
        $(#[$meta])*
        pub(crate) struct $name<R: $crate::core::real::Real, const L: usize = 1> {
            $( $(#[$fmeta])* pub $field: [$crate::lane_type!($kind, R); L], )*
        }

        // Written out because derives do not take type macros.
        impl<R: $crate::core::real::Real, const L: usize> Clone for $name<R, L> {
            fn clone(&self) -> Self {
                *self
            }
        }

        impl<R: $crate::core::real::Real, const L: usize> Copy for $name<R, L> {}

        impl<R: $crate::core::real::Real, const L: usize> PartialEq for $name<R, L> {
            fn eq(&self, other: &Self) -> bool {
                true $( && self.$field == other.$field )*
            }
        }

        impl<R: $crate::core::real::Real, const L: usize> std::fmt::Debug for $name<R, L> {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.debug_struct(stringify!($name))
                    $( .field(stringify!($field), &self.$field) )*
                    .finish()
            }
        }

        impl<R: $crate::core::real::Real, const L: usize> Default for $name<R, L> {
            fn default() -> Self {
                Self { $( $field: [$init; L], )* }
            }
        }

        impl<R: $crate::core::real::Real, const L: usize> $crate::core::fields::Fields<R> for $name<R, L> {
            fn visit(&mut self, l: usize, v: &mut impl $crate::core::fields::Visit<R>) {
                $( $crate::visit_field!($kind, v, stringify!($field), &mut self.$field[l]); )*
            }
        }
    };
}

/// Declares a record of scalar reals for one instance, with the formula
/// that fills each field from a source value, and its structure-of-arrays
/// form for a block of lanes.
#[macro_export]
macro_rules! real_fields {
    (
        $(#[$meta:meta])*
        pub(crate) struct $name:ident from $src:ident: $srcty:ty, lanes $lanes:ident {
            $( $(#[$fmeta:meta])* $field:ident = $formula:expr ),* $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub struct $name<R> {
            $( $(#[$fmeta])* pub $field: R, )*
        }

        impl<R: $crate::core::real::Real> $name<R> {
            /// The record in the working precision.
            pub fn new($src: &$srcty) -> Self {
                Self { $( $field: R::from_f64($formula), )* }
            }
        }

        impl<R: $crate::core::real::Real> $crate::core::fields::Fields<R> for $name<R> {
            fn visit(&mut self, _: usize, v: &mut impl $crate::core::fields::Visit<R>) {
                $( v.real(stringify!($field), &mut self.$field); )*
            }
        }

        #[doc = concat!("[`", stringify!($name), "`] for a block of `L` lanes, field by field.")]
        #[derive(Debug, Clone, Copy)]
        pub struct $lanes<R, const L: usize> {
            $( pub $field: [R; L], )*
        }

        impl<R: $crate::core::real::Real, const L: usize> $lanes<R, L> {
            pub fn new(c: &[$name<R>; L]) -> Self {
                Self { $( $field: c.map(|c| c.$field), )* }
            }

            #[inline(always)]
            pub fn lane(&self, l: usize) -> $name<R> {
                $name { $( $field: self.$field[l], )* }
            }
        }
    };
}

/// The kind of one field as storage sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Real,
    Count,
    Flag,
    Vec3,
    /// A ring of this many reals.
    Ring(usize),
}

impl Kind {
    /// Words the field takes in its buffer (per instance).
    pub(crate) fn words(self) -> usize {
        match self {
            Kind::Real | Kind::Count | Kind::Flag => 1,
            Kind::Vec3 => 3,
            Kind::Ring(n) => n,
        }
    }

    /// Whether the field lives in the real-valued buffer (else the u32 one).
    pub(crate) fn is_real(self) -> bool {
        !matches!(self, Kind::Count | Kind::Flag)
    }
}

/// One field of a table: its name, kind and first word in its buffer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    pub name: &'static str,
    pub kind: Kind,
    pub index: usize,
}

/// The fields of a record, in visit order, with their buffer indices: reals
/// and u32 words are numbered apart, each from its own start.
pub(crate) fn table<R: Real, T: Fields<R>>(
    mut value: T,
    real_start: usize,
    word_start: usize,
) -> Vec<Field> {
    struct Collect {
        fields: Vec<Field>,
        real: usize,
        word: usize,
    }
    impl Collect {
        fn push(&mut self, name: &'static str, kind: Kind) {
            let next = if kind.is_real() {
                &mut self.real
            } else {
                &mut self.word
            };
            self.fields.push(Field {
                name,
                kind,
                index: *next,
            });
            *next += kind.words();
        }
    }
    impl<R> Visit<R> for Collect {
        fn real(&mut self, name: &'static str, _: &mut R) {
            self.push(name, Kind::Real)
        }
        fn count(&mut self, name: &'static str, _: &mut u32) {
            self.push(name, Kind::Count)
        }
        fn flag(&mut self, name: &'static str, _: &mut bool) {
            self.push(name, Kind::Flag)
        }
        fn vec3(&mut self, name: &'static str, _: &mut [R; 3]) {
            self.push(name, Kind::Vec3)
        }
        fn ring(&mut self, name: &'static str, v: &mut [R]) {
            self.push(name, Kind::Ring(v.len()))
        }
    }
    let mut c = Collect {
        fields: Vec::new(),
        real: real_start,
        word: word_start,
    };
    value.visit(0, &mut c);
    c.fields
}

/// Words a table takes: (reals, u32 words).
pub(crate) fn words(fields: &[Field]) -> (usize, usize) {
    fields.iter().fold((0, 0), |(r, w), f| {
        if f.kind.is_real() {
            (r + f.kind.words(), w)
        } else {
            (r, w + f.kind.words())
        }
    })
}

/// Field-major storage of one record kind for `n` instances: word `w` of
/// instance `i` sits at `w * n + i`, so neighbouring GPU threads touch
/// neighbouring words.
#[derive(Debug, Clone)]
pub(crate) struct FieldMajor<R> {
    pub n: usize,
    pub reals: Vec<R>,
    pub words: Vec<u32>,
}

impl<R: Real> FieldMajor<R> {
    /// Zeroed storage for `n` instances of records taking `words` words.
    pub fn new(n: usize, (reals, words): (usize, usize)) -> Self {
        Self {
            n,
            reals: vec![R::ZERO; reals * n],
            words: vec![0; words * n],
        }
    }

    /// Writes lane `l` of `value` as instance `i`, from the given starts.
    pub(crate) fn store<T: Fields<R>>(
        &mut self,
        i: usize,
        value: &mut T,
        l: usize,
        start: (usize, usize),
    ) {
        value.visit(
            l,
            &mut Walk::<R, true> {
                store: self,
                i,
                real: start.0,
                word: start.1,
            },
        );
    }

    /// Reads instance `i` into lane `l` of `value`, from the given starts.
    pub(crate) fn load<T: Fields<R>>(
        &mut self,
        i: usize,
        value: &mut T,
        l: usize,
        start: (usize, usize),
    ) {
        value.visit(
            l,
            &mut Walk::<R, false> {
                store: self,
                i,
                real: start.0,
                word: start.1,
            },
        );
    }
}

/// A walk that copies fields into (`STORE`) or out of field-major storage.
struct Walk<'a, R, const STORE: bool> {
    store: &'a mut FieldMajor<R>,
    i: usize,
    real: usize,
    word: usize,
}

impl<R: Real, const STORE: bool> Walk<'_, R, STORE> {
    fn real_at(&mut self, v: &mut R) {
        let at = self.real * self.store.n + self.i;
        if STORE {
            self.store.reals[at] = *v;
        } else {
            *v = self.store.reals[at];
        }
        self.real += 1;
    }

    fn word_at(&mut self, v: &mut u32) {
        let at = self.word * self.store.n + self.i;
        if STORE {
            self.store.words[at] = *v;
        } else {
            *v = self.store.words[at];
        }
        self.word += 1;
    }
}

impl<R: Real, const STORE: bool> Visit<R> for Walk<'_, R, STORE> {
    fn real(&mut self, _: &'static str, v: &mut R) {
        self.real_at(v)
    }
    fn count(&mut self, _: &'static str, v: &mut u32) {
        self.word_at(v)
    }
    fn flag(&mut self, _: &'static str, v: &mut bool) {
        let mut w = *v as u32;
        self.word_at(&mut w);
        *v = w != 0;
    }
    fn vec3(&mut self, _: &'static str, v: &mut [R; 3]) {
        for x in v {
            self.real_at(x);
        }
    }
    fn ring(&mut self, _: &'static str, v: &mut [R]) {
        for x in v {
            self.real_at(x);
        }
    }
}

/// The filled slots of a ring written `count` times, oldest first.
pub(crate) fn ring_in_order<T: Copy>(ring: &[T], count: u32) -> impl Iterator<Item = T> + '_ {
    let cap = ring.len();
    let n = (count as usize).min(cap);
    let first = count as usize - n;
    (first..count as usize).map(move |j| ring[j % cap])
}
