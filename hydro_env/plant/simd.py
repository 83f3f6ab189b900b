"""Eight plants in one machine register: a numba type for an LLVM ``<8 x double>`` vector.

The batched kernel advances plants in blocks of ``WIDTH`` = 8, one plant per SIMD element (AVX-512
holds 8 doubles; on narrower hardware LLVM splits the vector). The physics functions are written
once, generically: every operation they use works both on a float (the single plant) and on a
``F64x8`` (eight plants), so the single env and the batch run the same source and, because each
vector instruction is the IEEE operation of its scalar twin (no fast-math, no contraction), give
the same bits plant by plant.

What generic code may use (scalar and vector alike):
  ``+ - * /``, unary ``-``, the comparisons (a ``B1x8`` mask for vectors), ``& | ~`` on masks,
  ``select(mask, a, b)``, ``vsqrt``, ``vabs``, ``any_plant(mask)`` / ``all_plants(mask)`` (branch
  only when the plants agree), ``splat`` and the memory accessors ``ld`` / ``ld2`` / ``st`` on the
  views below (one plant, a block of eight, or plant q of a block).
Functions without a vector instruction (sin, cos, acos, the fatigue counter) go plant by plant with
``plant_value(v, q)`` / ``with_plant_value(v, q, x)``. (A SIMD element is called a *plant* here:
"lane" is an actuator in the rest of the package.)
"""
import operator

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.core.typing.templates import AbstractTemplate, infer_global, signature
from numba.extending import intrinsic, lower_builtin, models, register_model

WIDTH = 8


class F64x8Type(types.Type):
    def __init__(self):
        super().__init__(name="F64x8")


class B1x8Type(types.Type):
    def __init__(self):
        super().__init__(name="B1x8")


f64x8 = F64x8Type()
b1x8 = B1x8Type()
_VEC = ir.VectorType(ir.DoubleType(), WIDTH)
_MASK = ir.VectorType(ir.IntType(1), WIDTH)


@register_model(F64x8Type)
class _F64x8Model(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, _VEC)


@register_model(B1x8Type)
class _B1x8Model(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, _MASK)


# ------------------------------------------------------------------ construction, lanes, memory
@intrinsic
def plant_value(typingctx, v, k):
    """Element k of a vector (a float)."""
    if isinstance(v, F64x8Type) and isinstance(k, types.Integer):
        def codegen(context, builder, sig, args):
            return builder.extract_element(args[0], args[1])
        return types.float64(v, k), codegen


@intrinsic
def with_plant_value(typingctx, v, k, x):
    """A copy of vector v with element k set to x."""
    if isinstance(v, F64x8Type) and isinstance(k, types.Integer):
        def codegen(context, builder, sig, args):
            xv = context.cast(builder, args[2], sig.args[2], types.float64)
            return builder.insert_element(args[0], xv, args[1])
        return f64x8(v, k, x), codegen


def _is_vec(t):
    return isinstance(t, F64x8Type)


def _is_num(t):
    return isinstance(t, (types.Float, types.Integer, types.Boolean))


def _to_vec(context, builder, ty, val):
    """A vector from a vector or a number (splat)."""
    if _is_vec(ty):
        return val
    x = context.cast(builder, val, ty, types.float64)
    v = builder.insert_element(ir.Constant(_VEC, ir.Undefined), x, ir.Constant(ir.IntType(32), 0))
    return builder.shuffle_vector(v, ir.Constant(_VEC, ir.Undefined),
                                  ir.Constant(ir.VectorType(ir.IntType(32), WIDTH), [0] * WIDTH))


_ARITH = {operator.add: "fadd", operator.sub: "fsub", operator.mul: "fmul", operator.truediv: "fdiv",
          operator.iadd: "fadd", operator.isub: "fsub", operator.imul: "fmul", operator.itruediv: "fdiv"}
_CMP = {operator.lt: "<", operator.le: "<=", operator.gt: ">", operator.ge: ">=", operator.eq: "=="}


def _register_vector_binop(op, result):
    @infer_global(op)
    class _Template(AbstractTemplate):
        def generic(self, args, kws):
            if len(args) == 2 and (_is_vec(args[0]) or _is_vec(args[1])) and all(_is_vec(a) or _is_num(a) for a in args):
                return signature(result, *args)

    def lower(context, builder, sig, args):
        a = _to_vec(context, builder, sig.args[0], args[0])
        b = _to_vec(context, builder, sig.args[1], args[1])
        if op in _ARITH:
            return getattr(builder, _ARITH[op])(a, b)
        if op is operator.ne:
            return builder.fcmp_unordered("!=", a, b)  # as Python's != (True against a NaN)
        return builder.fcmp_ordered(_CMP[op], a, b)

    for ta, tb in ((F64x8Type, F64x8Type), (F64x8Type, types.Number), (types.Number, F64x8Type),
                   (F64x8Type, types.Boolean), (types.Boolean, F64x8Type)):
        lower_builtin(op, ta, tb)(lower)


for _op in _ARITH:
    _register_vector_binop(_op, f64x8)
for _op in list(_CMP) + [operator.ne]:
    _register_vector_binop(_op, b1x8)


@infer_global(operator.neg)
class _NegTemplate(AbstractTemplate):
    def generic(self, args, kws):
        if len(args) == 1 and _is_vec(args[0]):
            return signature(f64x8, *args)


@lower_builtin(operator.neg, F64x8Type)
def _lower_neg(context, builder, sig, args):
    return builder.fneg(args[0])


def _register_mask_op(op, fn):
    @infer_global(op)
    class _Template(AbstractTemplate):
        def generic(self, args, kws):
            if len(args) == 2 and all(isinstance(a, B1x8Type) for a in args):
                return signature(b1x8, *args)

    @lower_builtin(op, B1x8Type, B1x8Type)
    def lower(context, builder, sig, args):
        return getattr(builder, fn)(args[0], args[1])


_register_mask_op(operator.and_, "and_")
_register_mask_op(operator.or_, "or_")


@infer_global(operator.invert)
class _InvertTemplate(AbstractTemplate):
    def generic(self, args, kws):
        if len(args) == 1 and isinstance(args[0], B1x8Type):
            return signature(b1x8, *args)


@lower_builtin(operator.invert, B1x8Type)
def _lower_invert(context, builder, sig, args):
    return builder.not_(args[0])


# ------------------------------------------------------------------ generic functions (float or F64x8)
# All are intrinsics: their code is emitted in the caller, so no call survives into the hot loop.
def _math_intrinsic(context, builder, name, x, vec):
    t = _VEC if vec else ir.DoubleType()
    fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(t, [t]), f"llvm.{name}.{'v8f64' if vec else 'f64'}")
    return builder.call(fn, [x])


def _unary(name):
    @intrinsic
    def _u(typingctx, x):
        if _is_vec(x):
            def codegen(context, builder, sig, args):
                return _math_intrinsic(context, builder, name, args[0], True)
            return f64x8(x), codegen
        if _is_num(x):
            def codegen(context, builder, sig, args):
                v = context.cast(builder, args[0], sig.args[0], types.float64)
                return _math_intrinsic(context, builder, name, v, False)
            return types.float64(x), codegen
    return _u


vsqrt = _unary("sqrt")
vsqrt.__doc__ = "Square root (the IEEE instruction, no errno: pass a value >= 0)."
vabs = _unary("fabs")


@intrinsic
def select(typingctx, mask, a, b):
    """``a where mask else b``, elementwise; for a scalar mask ``a if mask else b`` (both evaluated)."""
    if isinstance(mask, B1x8Type) and all(_is_vec(t) or _is_num(t) for t in (a, b)):
        def codegen(context, builder, sig, args):
            return builder.select(args[0], _to_vec(context, builder, sig.args[1], args[1]),
                                  _to_vec(context, builder, sig.args[2], args[2]))
        return f64x8(mask, a, b), codegen
    if isinstance(mask, types.Boolean) and _is_num(a) and _is_num(b):
        def codegen(context, builder, sig, args):
            return builder.select(args[0], context.cast(builder, args[1], sig.args[1], types.float64),
                                  context.cast(builder, args[2], sig.args[2], types.float64))
        return types.float64(mask, a, b), codegen


@intrinsic
def any_plant(typingctx, mask):
    """True when the mask holds in at least one lane (a scalar condition: itself)."""
    if isinstance(mask, B1x8Type):
        def codegen(context, builder, sig, args):
            bits = builder.bitcast(args[0], ir.IntType(WIDTH))
            return builder.icmp_unsigned("!=", bits, ir.Constant(ir.IntType(WIDTH), 0))
        return types.boolean(mask), codegen
    if isinstance(mask, types.Boolean):
        def codegen(context, builder, sig, args):
            return args[0]
        return types.boolean(mask), codegen


@intrinsic
def all_plants(typingctx, mask):
    """True when the mask holds in every lane (a scalar condition: itself). With any_plant, the way
    generic code keeps the scalar's fast paths: ``if all_plants(c): return cheap`` skips the general
    (select) form for one plant, and for a block whenever its eight plants agree."""
    if isinstance(mask, B1x8Type):
        def codegen(context, builder, sig, args):
            bits = builder.bitcast(args[0], ir.IntType(WIDTH))
            return builder.icmp_unsigned("==", bits, ir.Constant(ir.IntType(WIDTH), (1 << WIDTH) - 1))
        return types.boolean(mask), codegen
    if isinstance(mask, types.Boolean):
        def codegen(context, builder, sig, args):
            return args[0]
        return types.boolean(mask), codegen


@intrinsic
def splat(typingctx, like, x):
    """x as the type of ``like``: a vector of x for a vector, x itself (a float) for a number."""
    if _is_num(x) and (_is_vec(like) or _is_num(like)):
        res = f64x8 if _is_vec(like) else types.float64

        def codegen(context, builder, sig, args):
            if _is_vec(sig.args[0]):
                return _to_vec(context, builder, sig.args[1], args[1])
            return context.cast(builder, args[1], sig.args[1], types.float64)
        return res(like, x), codegen


# ------------------------------------------------------------------ plant memory views
# Plant memory is passed to the generic physics as a *view*: a bare pointer (no reference count,
# so numba's inliner adds no incref/decref pairs around every inlined call, which cost ~12 calls
# per derivative), in one of three kinds:
#   plant_view(a)      one plant: a per-plant array (x[i]; lp[lane, k])          -> floats
#   block_view(a)      a block of 8 plants, plant q in the last axis (x[i, q])  -> F64x8 vectors
#   column_view(a, q)  plant q of a block                                         -> floats
# ld / ld2 / st read and write all three, so code written once runs on one plant, on eight plants
# at once, or on plant q of a block. The arrays must be C-contiguous float64 and stay alive: numba
# frees an array after its last use *as an array*, so a view of a local array needs a later use
# (the kernels pass caller-owned workspaces instead).
class MemoryView(types.Type):
    def __init__(self, kind):
        self.kind = kind
        super().__init__(name=f"MemoryView({kind})")


_VIEW_KINDS = {k: MemoryView(k) for k in "svc"}


@register_model(MemoryView)
class _MemoryViewModel(models.StructModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, [("ptr", types.CPointer(types.float64)), ("ncols", types.intp)])


def _c_float_array(a, ndims):
    return isinstance(a, types.Array) and a.dtype == types.float64 and a.layout == "C" and a.ndim in ndims


def _make_view(context, builder, arr_ty, arr, kind, ncols_axis, q=None, q_ty=None):
    ary = context.make_array(arr_ty)(context, builder, arr)
    view = cgutils.create_struct_proxy(_VIEW_KINDS[kind])(context, builder)
    ptr = ary.data
    if q is not None:
        ptr = builder.gep(ptr, [context.cast(builder, q, q_ty, types.intp)])
    view.ptr = ptr
    if ncols_axis is None:
        view.ncols = ir.Constant(ir.IntType(64), 0)
    else:
        view.ncols = cgutils.unpack_tuple(builder, ary.shape)[ncols_axis]
    return view._getvalue()


@intrinsic
def plant_view(typingctx, a):
    """View of one plant's memory: a C float64 array of 1 or 2 dimensions (rows, or (lane, k))."""
    if _c_float_array(a, (1, 2)):
        def codegen(context, builder, sig, args):
            return _make_view(context, builder, sig.args[0], args[0], "s", 1 if sig.args[0].ndim == 2 else None)
        return _VIEW_KINDS["s"](a), codegen


@intrinsic
def block_view(typingctx, a):
    """View of a block's memory: a C float64 array (rows, 8) or (lane, k, 8)."""
    if _c_float_array(a, (2, 3)):
        def codegen(context, builder, sig, args):
            return _make_view(context, builder, sig.args[0], args[0], "v", 1 if sig.args[0].ndim == 3 else None)
        return _VIEW_KINDS["v"](a), codegen


@intrinsic
def column_view(typingctx, a, q):
    """View of plant q of a block (rows, 8) or (lane, k, 8): scalar access to a[..., q]."""
    if _c_float_array(a, (2, 3)) and isinstance(q, types.Integer):
        def codegen(context, builder, sig, args):
            return _make_view(context, builder, sig.args[0], args[0], "c", 1 if sig.args[0].ndim == 3 else None,
                              args[1], sig.args[1])
        return _VIEW_KINDS["c"](a, q), codegen


@intrinsic
def block_rows_view(typingctx, a, start, ncols):
    """Block view of rows start.. of a C float64 (rows, 8) workspace, addressed as (lane, k) with
    ``ncols`` columns by ld2 (0 for 1-D use). The workspace must outlive the view: numba frees an
    array after its last use as an array, and a view does not count as one."""
    if _c_float_array(a, (2,)) and isinstance(start, types.Integer) and isinstance(ncols, types.Integer):
        def codegen(context, builder, sig, args):
            ary = context.make_array(sig.args[0])(context, builder, args[0])
            view = cgutils.create_struct_proxy(_VIEW_KINDS["v"])(context, builder)
            off = builder.mul(context.cast(builder, args[1], sig.args[1], types.intp), ir.Constant(ir.IntType(64), WIDTH))
            view.ptr = builder.gep(ary.data, [off])
            view.ncols = context.cast(builder, args[2], sig.args[2], types.intp)
            return view._getvalue()
        return _VIEW_KINDS["v"](a, start, ncols), codegen


def _view_pointer(context, builder, kind, view_val, flat):
    """Address of flat element ``flat`` (an i64) of a view."""
    ptr = builder.extract_value(view_val, 0)
    if kind in "vc":
        flat = builder.mul(flat, ir.Constant(ir.IntType(64), WIDTH))
    p = builder.gep(ptr, [flat])
    return builder.bitcast(p, _VEC.as_pointer()) if kind == "v" else p


def _flat_index(context, builder, view_val, idx_vals, idx_tys):
    i = context.cast(builder, idx_vals[0], idx_tys[0], types.intp)
    if len(idx_vals) == 2:
        ncols = builder.extract_value(view_val, 1)
        j = context.cast(builder, idx_vals[1], idx_tys[1], types.intp)
        i = builder.add(builder.mul(i, ncols), j)
    return i


def _make_ld(n_index):
    def typer(typingctx, a, *idx):
        if len(idx) != n_index or not all(isinstance(i, types.Integer) for i in idx):
            return None
        if isinstance(a, MemoryView):
            kind = a.kind

            def codegen(context, builder, sig, args):
                flat = _flat_index(context, builder, args[0], args[1:], sig.args[1:])
                return builder.load(_view_pointer(context, builder, kind, args[0], flat), align=8)
            return (f64x8 if kind == "v" else types.float64)(a, *idx), codegen
        if isinstance(a, types.Array) and a.dtype == types.float64 and a.ndim == n_index:  # a plain array
            def codegen(context, builder, sig, args):
                ary = context.make_array(sig.args[0])(context, builder, args[0])
                inds = [context.cast(builder, v, t, types.intp) for v, t in zip(args[1:], sig.args[1:])]
                p = cgutils.get_item_pointer2(context, builder, data=ary.data, shape=cgutils.unpack_tuple(builder, ary.shape),
                                              strides=cgutils.unpack_tuple(builder, ary.strides), layout=sig.args[0].layout,
                                              inds=inds, wraparound=False, boundscheck=False)
                return builder.load(p, align=8)
            return types.float64(a, *idx), codegen
        return None
    return typer


@intrinsic
def ld(typingctx, a, i):
    """Row i of plant memory (a view, or a 1-D array): a float, or an F64x8 for a block view.
    No bounds or wrap-around check (the indices are layout constants)."""
    return _make_ld(1)(typingctx, a, i)


@intrinsic
def ld2(typingctx, a, i, j):
    """Element (i, j) of 2-D plant memory (lp[lane, k]): a float, or an F64x8 for a block view."""
    return _make_ld(2)(typingctx, a, i, j)


@intrinsic
def st(typingctx, a, i, v):
    """Row i of plant memory = v (a number is broadcast over a block view)."""
    if not isinstance(i, types.Integer):
        return None
    if isinstance(a, MemoryView):
        kind = a.kind
        if kind in "sc" and not _is_num(v):
            return None
        if kind == "v" and not (_is_vec(v) or _is_num(v)):
            return None

        def codegen(context, builder, sig, args):
            flat = context.cast(builder, args[1], sig.args[1], types.intp)
            p = _view_pointer(context, builder, kind, args[0], flat)
            if kind == "v":
                val = _to_vec(context, builder, sig.args[2], args[2])
            else:
                val = context.cast(builder, args[2], sig.args[2], types.float64)
            builder.store(val, p, align=8)
            return context.get_dummy_value()
        return types.none(a, i, v), codegen
    if isinstance(a, types.Array) and a.dtype == types.float64 and a.ndim == 1 and _is_num(v):  # a plain array
        def codegen(context, builder, sig, args):
            ary = context.make_array(sig.args[0])(context, builder, args[0])
            ind = context.cast(builder, args[1], sig.args[1], types.intp)
            p = cgutils.get_item_pointer2(context, builder, data=ary.data, shape=cgutils.unpack_tuple(builder, ary.shape),
                                          strides=cgutils.unpack_tuple(builder, ary.strides), layout=sig.args[0].layout,
                                          inds=[ind], wraparound=False, boundscheck=False)
            builder.store(context.cast(builder, args[2], sig.args[2], types.float64), p, align=8)
            return context.get_dummy_value()
        return types.none(a, i, v), codegen
    return None


def is_vector(x):
    """True (at compile time) for an F64x8; for overloads that pick a per-plant implementation."""
    return isinstance(x, F64x8Type)


@intrinsic
def view_column(typingctx, view, q):
    """Plant q of a block view, as a column view."""
    if isinstance(view, MemoryView) and view.kind == "v" and isinstance(q, types.Integer):
        def codegen(context, builder, sig, args):
            out = cgutils.create_struct_proxy(_VIEW_KINDS["c"])(context, builder)
            ptr = builder.extract_value(args[0], 0)
            out.ptr = builder.gep(ptr, [context.cast(builder, args[1], sig.args[1], types.intp)])
            out.ncols = builder.extract_value(args[0], 1)
            return out._getvalue()
        return _VIEW_KINDS["c"](view, q), codegen
