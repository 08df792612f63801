"""lagrange2c.emit.buildfiles: the generated Makefile, CMakeLists.txt and NAME.pc build and
install a library that a host compiles and links against."""

import os
import shutil
import subprocess

import pytest
from conftest import example

from lagrange2c.api import load
from lagrange2c.emit.buildfiles import build_files

NAME = "polytrope_2d"
HOST = r"""
#include <stdio.h>
#include "polytrope_2d.h"

int main(void)
{
    const double x[2] = {0.0, 0.3}, y[2] = {0.0, 0.0}, zero[2] = {0.0, 0.0};
    const double m[2] = {1.0, 1.0}, h[2] = {0.5, 0.5};
    double rho[2], drho_dt[2], ax[2], ay[2], pressure[2], du_dt[2], energy[2];
    polytrope_2d_particles p = {2, x, y, zero, zero, m, h, rho, drho_dt, ax, ay,
                                pressure, du_dt, energy};
    int code = polytrope_2d_evaluate(&p, NULL, NULL);
    if (code != POLYTROPE_2D_OK || polytrope_2d_evaluate(NULL, NULL, NULL) != POLYTROPE_2D_ERR_NULL) {
        fprintf(stderr, "%s\n", polytrope_2d_error_string(code));
        return 1;
    }
    printf("%.17g %.17g\n", rho[0], ax[0]);
    return rho[0] > 0.0 && ax[0] < 0.0 ? 0 : 1;
}
"""
CONSUMER = f"""cmake_minimum_required(VERSION 3.14)
project(consumer C)
find_package({NAME} 0.1 REQUIRED)
add_executable(host_static host.c)
target_link_libraries(host_static PRIVATE {NAME}::{NAME}_static)
add_executable(host_shared host.c)
target_link_libraries(host_shared PRIVATE {NAME}::{NAME})
"""
WARN = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]


def sh(*cmd, cwd=None, env=None):
    proc = subprocess.run(list(map(str, cmd)), cwd=cwd, capture_output=True, text=True,
                          env={**os.environ, **(env or {})}, timeout=300)
    assert proc.returncode == 0, f"{cmd}:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


@pytest.fixture(scope="module")
def model():
    return load(example(NAME))


@pytest.fixture
def project(model, tmp_path):
    src = tmp_path / "src"
    model.write_c(src)
    for fname, text in build_files(NAME, version="0.1.0").items():
        (src / fname).write_text(text)
    (tmp_path / "host.c").write_text(HOST)
    return tmp_path


def test_build_files_kinds():
    assert sorted(build_files(NAME)) == ["CMakeLists.txt", "Makefile", f"{NAME}.pc"]
    assert list(build_files(NAME, kinds="make,pkgconfig")) == ["Makefile", f"{NAME}.pc"]
    pc = build_files(NAME, kinds=["pkgconfig"], version="2.3.4", prefix="/opt/x")[f"{NAME}.pc"]
    assert "prefix=/opt/x\n" in pc and "Version: 2.3.4" in pc and f"-l{NAME}" in pc
    with pytest.raises(ValueError, match="unknown build file kind"):
        build_files(NAME, kinds=["meson"])
    with pytest.raises(ValueError, match="not a C identifier"):
        build_files("bad-name")


def test_makefile_and_pkgconfig(project):
    src, prefix = project / "src", project / "prefix"
    sh("make", "-j4", cwd=src, env={"OPENMP": "1"})
    assert (src / f"lib{NAME}.a").is_file() and (src / f"lib{NAME}.so").is_file()
    sh("make", "install", f"PREFIX={prefix}", cwd=src)
    pc = (prefix / "lib" / "pkgconfig" / f"{NAME}.pc").read_text()
    assert f"prefix={prefix}\n" in pc
    # static: link the archive directly; shared: through pkg-config
    sh("cc", *WARN, f"-I{prefix}/include", "host.c", prefix / "lib" / f"lib{NAME}.a",
       "-fopenmp", "-lm", "-o", "host_static", cwd=project)
    assert float(sh(project / "host_static").split()[0]) > 0
    if shutil.which("pkg-config"):
        flags = sh("pkg-config", "--cflags", "--libs", NAME,
                   env={"PKG_CONFIG_PATH": str(prefix / "lib" / "pkgconfig")}).split()
        sh("cc", *WARN, "host.c", *flags, f"-Wl,-rpath,{prefix}/lib", "-o", "host_shared",
           cwd=project)
        assert sh(project / "host_shared") == sh(project / "host_static")


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake is not installed")
def test_cmake_install_and_find_package(project):
    src, prefix, build = project / "src", project / "prefix", project / "build"
    sh("cmake", "-S", src, "-B", build, f"-DCMAKE_INSTALL_PREFIX={prefix}",
       "-DCMAKE_BUILD_TYPE=Release")
    sh("cmake", "--build", build, "-j4")
    assert (build / f"lib{NAME}.a").is_file() and (build / f"lib{NAME}.so").is_file()
    sh("cmake", "--install", build)
    libdirs = [p.parent for p in prefix.rglob(f"{NAME}Config.cmake")]
    assert libdirs, "no package config installed"
    pcs = list(prefix.rglob(f"{NAME}.pc"))
    assert pcs and f"prefix={prefix}\n" in pcs[0].read_text()
    consumer = project / "consumer"
    consumer.mkdir()
    (consumer / "CMakeLists.txt").write_text(CONSUMER)
    shutil.copy(project / "host.c", consumer / "host.c")
    sh("cmake", "-S", consumer, "-B", consumer / "build", f"-DCMAKE_PREFIX_PATH={prefix}",
       "-DCMAKE_C_FLAGS=-Wall -Wextra -Werror -pedantic", "-DCMAKE_C_STANDARD=99")
    sh("cmake", "--build", consumer / "build")
    out = sh(consumer / "build" / "host_static")
    assert float(out.split()[0]) > 0
    assert sh(consumer / "build" / "host_shared") == out
