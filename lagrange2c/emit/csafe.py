"""What may reach the emitted C from outside, and in what form.

Text from outside (the spec's path, descriptions) only ever lands in comments,
reduced to printable ASCII that cannot open or close one.  Names from the spec
(fields, the model name) become C identifiers: those that would collide with a
name the generated C declares, a macro of the headers it includes, or a system
header are refused at emit time with one line naming the key.
"""

from __future__ import annotations

import math
import re
from typing import SupportsFloat

from lagrange2c.errors import SpecError
from lagrange2c.ir.equations import Equations


def comment_text(text: object) -> str:
    """``text`` made safe inside a ``/* ... */`` comment: control and non-ASCII
    characters become '_' (a newline cannot end the comment line and start code),
    and no '*/' (or '/*', which -Wcomment rejects) survives."""
    out = re.sub(r"[^\x20-\x7e]", "_", str(text)).replace("??", "?_?")  # (no trigraphs)
    while "*/" in out or "/*" in out:
        out = out.replace("*/", "*_/").replace("/*", "/_*")
    return out


def c_double(value: SupportsFloat) -> str:
    """A double literal; a value that is not finite (1e300 squared) has none."""
    value = float(value)
    if not math.isfinite(value):
        raise SpecError(
            f"a constant of the model is not a finite double ({value}): "
            "use smaller values (a pair potential's range, a box size)"
        )
    text = repr(value)
    return text if any(ch in text for ch in ".en") else text + ".0"


# Identifiers the templates declare in the functions that also hold a model's
# loads (NAME_i, NAME_j) and temporaries: a spec name must not produce one.
TEMPLATE_LOCALS = frozenset(
    """
    p c o i j k s t n oi kj ctx mine first last cell row row_begin row_end seg_begin seg_end
    seg_shift nseg r2 r rinv sign_dx dx dy dz finite_check pos_i reach_i radius_i reach_ij
    h_j_cut h_ij_cut bound2 h_cell reach_cell d2_0 d2_1 d2_2 x_img y_img z_img lo hi next converged
    iteration geometry pool
""".split()
)

# Object-like macros of the headers NAME.c includes (<math.h>, <stdlib.h>, <string.h>,
# <stddef.h>, <omp.h>) and their reserved families: as a struct member they expand.
HEADER_MACROS = frozenset(
    """
    NULL EOF errno HUGE_VAL HUGE_VALF HUGE_VALL INFINITY NAN MATH_ERRNO MATH_ERREXCEPT
    math_errhandling EXIT_SUCCESS EXIT_FAILURE RAND_MAX MB_CUR_MAX DECIMAL_DIG
    bool true false complex imaginary I assert offsetof unix linux i386
    HUGE MAXFLOAT X_TLOSS DOMAIN SING OVERFLOW UNDERFLOW TLOSS PLOSS
""".split()
)
# A member of NAME_particles is also read by C++ hosts (and NAME.c compiles as C++).
CXX_KEYWORDS = frozenset(
    """
    alignas alignof and and_eq asm bitand bitor catch char16_t char32_t char8_t class compl
    concept consteval constexpr constinit const_cast co_await co_return co_yield decltype
    delete dynamic_cast explicit export friend mutable namespace new noexcept not not_eq
    nullptr operator or or_eq private protected public reinterpret_cast requires
    static_assert static_cast template this thread_local throw typeid typename using
    virtual wchar_t xor xor_eq
""".split()
)
# (L2C_: the macros of l2c_runtime.h, which NAME.c includes)
_MACRO_FAMILIES = re.compile(
    r"(M|FP|FLT|DBL|LDBL|INT|UINT|SIZE|PTRDIFF|SIG|LC|CHAR|SCHAR|UCHAR|L2C"
    r"|SHRT|USHRT|LONG|ULONG|LLONG|ULLONG|WCHAR|WINT)_\w*\Z"
    r"|E[0-9A-Z]\w*\Z|_\w*\Z|\w*__\w*\Z"
)

# Header stems an include path holding NAME.h would shadow (<math.h> ...): C99 and
# POSIX headers, OpenMP's, and those of the Python module cffi builds.
SYSTEM_HEADER_STEMS = frozenset(
    """
    assert complex ctype errno fenv float inttypes iso646 limits locale math setjmp signal
    stdalign stdarg stdatomic stdbool stddef stdint stdio stdlib stdnoreturn string tgmath
    threads time uchar wchar wctype alloca malloc memory unistd fcntl dlfcn pthread sched
    strings features endian omp python pyconfig pymacro
""".split()
)
# the pointers the passes declare (p_NAME, ctx_NAME, sorted_NAME) would shadow the
# model's own types and functions (p_particles ...) under these model names
_PREFIX_MODEL_NAMES = frozenset({"p", "ctx", "sorted"})


def check_model_name(name: str, file: str | None = None) -> None:
    if name.lower() in SYSTEM_HEADER_STEMS:
        raise SpecError(
            f"'{name}' would name a header {name}.h that shadows the system's "
            f"<{name.lower()}.h>: choose another model name",
            key="name",
            file=file,
        )
    if name in _PREFIX_MODEL_NAMES or name in HEADER_MACROS or _MACRO_FAMILIES.match(name):
        raise SpecError(
            f"'{name}' is reserved in the generated C: choose another model name", key="name", file=file
        )


def check_field_names(eqs: Equations, symbol_names: dict[str, bool], file: str | None = None) -> None:
    """Refuse a per-particle field whose C spelling is taken.

    ``symbol_names``: {name: assigned?} of every symbol the passes print.  A load of
    a field (FIELD_i) that a pass also assigns is a generated temporary of the same
    spelling (a field ``inv_h`` against the temporary 1/h_i): the same SymPy symbol,
    so the field's values would silently be replaced.
    """
    fields = [a for a in eqs.arrays if a.role == "input" and a.description.startswith("per-particle field")]
    names = [a.name for a in eqs.arrays]
    for a in fields:
        key = "[particles] fields"
        if a.name in HEADER_MACROS or _MACRO_FAMILIES.match(a.name):
            raise SpecError(
                f"'{a.name}' is a macro (or a reserved name) of the C headers the "
                "generated code includes: rename the field",
                key=key,
                file=file,
            )
        if a.name.startswith(eqs.name.upper() + "_"):
            raise SpecError(
                f"'{a.name}' is in the namespace of the model's own macros "
                f"({eqs.name.upper()}_...): rename the field",
                key=key,
                file=file,
            )
        if a.name in CXX_KEYWORDS:
            raise SpecError(
                f"'{a.name}' is a C++ keyword (the header is read by C++ hosts): rename the field",
                key=key,
                file=file,
            )
        if names.count(a.name) > 1:
            raise SpecError(
                f"'{a.name}' is the name of a generated array: rename the field", key=key, file=file
            )
        for side in "ij":
            local = f"{a.name}_{side}"
            if local in TEMPLATE_LOCALS or symbol_names.get(local):
                raise SpecError(
                    f"'{a.name}' collides with a name the generated C uses ({local}): rename the field",
                    key=key,
                    file=file,
                )


def check_parameter_names(eqs: Equations, file: str | None = None) -> None:
    """Refuse a run-time parameter whose name cannot be a member of NAME_parameters:
    a macro of the headers NAME.c includes, the model's own macro namespace, or a C++
    keyword (C++ hosts read the struct)."""
    for name, _ in eqs.runtime_parameters:
        why = (
            "a macro (or a reserved name) of the C headers the generated code includes"
            if name in HEADER_MACROS or _MACRO_FAMILIES.match(name)
            else f"in the namespace of the model's own macros ({eqs.name.upper()}_...)"
            if name.startswith(eqs.name.upper() + "_")
            else "a C++ keyword (the header is read by C++ hosts)"
            if name in CXX_KEYWORDS
            else None
        )
        if why:
            raise SpecError(
                f"'{name}' is {why}: it cannot be a field of {eqs.name}_parameters; rename the parameter",
                key="[codegen] runtime_parameters",
                file=file,
            )
