"""Raw memory from compiled callbacks: what a numba ``cfunc`` that MuJoCo calls as a C
function needs to reach arrays it is not handed.

MuJoCo gives a callback only ``(m, d, ...)``; the numbers a callback works on live in numpy
arrays found through a table of addresses. These intrinsics turn an address (an int64) into a
typed pointer, load or store a double at one, and read a process-global table through an
external symbol resolved by ``llvmlite.binding.add_symbol`` (so the compiled code embeds no
address and can be cached across processes).
"""

from __future__ import annotations

from typing import Any

import llvmlite.binding as ll
import llvmlite.ir as ir
import numpy as np
from numba import types
from numba.extending import intrinsic


@intrinsic
def address(typingctx, ptr):
    """The int64 address of a ``void*`` (MuJoCo's ``m`` or ``d``)."""
    sig = types.int64(types.voidptr)

    def codegen(context, builder, signature, args):
        return builder.ptrtoint(args[0], ir.IntType(64))

    return sig, codegen


@intrinsic
def load(typingctx, addr):
    """The double at ``addr``."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.load(builder.inttoptr(args[0], ir.DoubleType().as_pointer()))

    return sig, codegen


@intrinsic
def store(typingctx, addr, value):
    """Write the double ``value`` at ``addr``."""
    sig = types.void(types.int64, types.float64)

    def codegen(context, builder, signature, args):
        builder.store(args[1], builder.inttoptr(args[0], ir.DoubleType().as_pointer()))
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def int64_pointer(typingctx, addr):
    """``addr`` as an ``int64*`` (index it, or wrap it in ``numba.carray``)."""
    sig = types.CPointer(types.int64)(types.int64)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], ir.IntType(64).as_pointer())

    return sig, codegen


@intrinsic
def float64_pointer(typingctx, addr):
    """``addr`` as a ``double*``."""
    sig = types.CPointer(types.float64)(types.int64)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], ir.DoubleType().as_pointer())

    return sig, codegen


def global_table(symbol: str, table: np.ndarray) -> Any:
    """Publish the int64 array ``table`` under ``symbol`` and return an intrinsic that gives
    compiled code an ``int64*`` to it (the array must live as long as the process)."""
    ll.add_symbol(symbol, table.ctypes.data)

    @intrinsic
    def table_pointer(typingctx):
        sig = types.CPointer(types.int64)()

        def codegen(context, builder, signature, args):
            module = builder.module
            gv = module.globals.get(symbol)
            if gv is None:
                gv = ir.GlobalVariable(module, ir.IntType(64), symbol)
                gv.linkage = "external"
            return builder.bitcast(gv, ir.IntType(64).as_pointer())

        return sig, codegen

    return table_pointer


@intrinsic
def load_int32(typingctx, addr):
    """The C ``int`` at ``addr``, as an int64 (MuJoCo's counters, ``d->nefc``)."""
    sig = types.int64(types.int64)

    def codegen(context, builder, signature, args):
        value = builder.load(builder.inttoptr(args[0], ir.IntType(32).as_pointer()))
        return builder.sext(value, ir.IntType(64))

    return sig, codegen
