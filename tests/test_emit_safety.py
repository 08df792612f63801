"""What reaches the emitted C from outside: paths only as safe comments, names that
cannot collide with generated ones, macros or system headers, finite constants."""

import re
import shutil
import subprocess

import numpy as np
import pytest
from conftest import ROOT, example

from lagrange2c.api import load, loads
from lagrange2c.errors import SpecError

POLYTROPE_2D = example("polytrope_2d").read_text()
HOSTILE_DIR = ('evil */\n__attribute__((constructor)) static void pwn(void) '
               '{ remove("MARKER"); }\n/* x')


def _with_field(field, name="fielded"):
    return (POLYTROPE_2D.replace('"polytrope_2d"', f'"{name}"')
            .replace("K*rho", f"{field}*rho").replace("K = 1.0\n", "")
            + f'\n[particles]\nfields = ["{field}"]\n')


def _comments_removed(c_text):
    return re.sub(r"/\*.*?\*/", "", c_text, flags=re.S)


def test_a_spec_under_a_hostile_directory_name_emits_no_code_from_the_path(tmp_path):
    spec = tmp_path / HOSTILE_DIR / "m.toml"
    spec.parent.mkdir(parents=True)
    spec.write_text(POLYTROPE_2D.replace('"polytrope_2d"', '"hostile_path"'))
    marker = tmp_path / "MARKER"
    marker.write_text("still here")
    model = load(spec)
    for text in (model.source.header, model.source.source):  # (l2c_runtime.h names no spec)
        assert "pwn" not in _comments_removed(text)
        header = text.split("*/", 1)[0]
        assert "\n__attribute__" not in header and "evil *_/" in header
    model.compile()  # (building and loading it runs nothing of the path)
    assert marker.read_text() == "still here"


@pytest.mark.parametrize("field", ["inv_h", "reach", "radius", "pos"])
def test_a_field_spelled_like_a_generated_local_is_refused_naming_the_key(field):
    with pytest.raises(SpecError, match=r"\[particles\] fields: '\w+' collides") as e:
        loads(_with_field(field)).source
    assert "\n" not in str(e.value)


def test_a_field_named_inv_h_never_gives_silently_wrong_accelerations():
    """Before: accepted, the field's load and the temporary 1/h_i were one symbol."""
    adaptive = example("entropy_gas_1d").read_text()
    with pytest.raises(SpecError, match="inv_h"):
        loads(adaptive.replace('"A"', '"inv_h"').replace("A*rho", "inv_h*rho")).source


@pytest.mark.parametrize("field", ["NULL", "errno", "M_PI", "INFINITY", "EOF", "HUGE_VAL",
                                   "NAN", "EXIT_FAILURE", "FLT_MAX", "EDOM", "bool"])
def test_a_field_named_like_a_c_macro_is_refused_with_one_line(field):
    with pytest.raises(SpecError, match=r"\[particles\] fields: .* macro") as e:
        loads(_with_field(field)).source
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("field,problem", [("FIELDED_PARALLEL_FOR", "model's own macros"),
                                           ("new", "C\\+\\+ keyword"), ("namespace", "C\\+\\+ keyword")])
def test_a_field_named_like_a_model_macro_or_a_cpp_keyword_is_refused(field, problem):
    with pytest.raises(SpecError, match=problem):
        loads(_with_field(field)).source


@pytest.mark.parametrize("name", ["math", "stdlib", "Math", "omp", "string", "p", "ctx"])
def test_a_model_name_that_would_shadow_a_header_or_a_type_is_refused(name):
    with pytest.raises(SpecError, match=r"^shadow.toml: name: ") as e:
        loads(POLYTROPE_2D.replace('"polytrope_2d"', f'"{name}"'), source="shadow.toml").source
    with pytest.raises(SpecError):  # (refused before any build or cache look-up)
        loads(POLYTROPE_2D.replace('"polytrope_2d"', f'"{name}"')).compile()
    assert "\n" not in str(e.value)


def test_a_pair_potential_range_whose_square_overflows_is_refused():
    spec = POLYTROPE_2D.replace('"polytrope_2d"', '"far_range"') + (
        '\n[[pair_potentials]]\nname = "wall"\npotential = "m_i*m_j*(1 - r)**2"\n'
        'range = 1e300\n')
    with pytest.raises(SpecError, match="^far.toml: .*not a finite double"):
        loads(spec, source="far.toml").source


def test_a_coefficient_beyond_the_doubles_is_refused_not_printed_as_inf():
    spec = (POLYTROPE_2D.replace('"polytrope_2d"', '"big_k"').replace("K = 1.0", "K = 1e300")
            .replace("K*rho", "K*K*rho"))
    with pytest.raises(SpecError, match="^big.toml: .*not a finite double"):
        loads(spec, source="big.toml").source


@pytest.mark.parametrize("field", ["inv_width", "fabs", "size_t", "free", "f", "dfdq", "t0",
                                   "factor", "omp_get_thread_num"])
def test_an_accepted_unusual_field_name_gives_the_same_accelerations_as_a_plain_one(field):
    n, rng = 40, np.random.default_rng(3)
    x = rng.random((n, 2))
    v = 0.1 * rng.normal(size=(n, 2))
    m, h = np.full(n, 1.0 / n), np.full(n, 0.3)
    k = 1.0 + 0.1 * x[:, 0]
    plain = loads(_with_field("K", "plain_k")).compile().evaluate(x, v, m, h, {"K": k})
    odd = loads(_with_field(field, f"odd_{field}")).compile().evaluate(x, v, m, h, {field: k})
    np.testing.assert_array_equal(plain["a"], odd["a"])


@pytest.mark.skipif(not shutil.which("g++"), reason="no C++ compiler")
@pytest.mark.parametrize("name", ["polytrope_2d", "adaptive_polytrope_3d", "self_gravitating_blob_3d"])
def test_the_golden_c_compiles_as_cpp(name, tmp_path):
    src = ROOT / "generated" / name / f"{name}.c"
    proc = subprocess.run(["g++", "-x", "c++", "-std=c++11", "-Wall", "-Wextra", "-Werror",
                           "-fsyntax-only", f"-I{src.parent}", f"-I{src.parent.parent}", str(src)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]
