// host.cpp: the C++11 twin of host.c (same command line, input and output formats).
//   host_cpp STATE.txt [DT [STEPS]]
// The emitted header is C with extern "C" guards, so it is included as is.
#include "model_select.h"

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

typedef std::vector<double> column;

// The model's scratch memory, kept from one evaluation to the next.
struct Workspace {
    MODEL(workspace) *ws;
    Workspace() : ws(MODEL(workspace_new)())
    {
        if (!ws) throw std::runtime_error("out of memory");
    }
    ~Workspace() { MODEL(workspace_free)(ws); }
    Workspace(const Workspace &) = delete;
    Workspace &operator=(const Workspace &) = delete;
};

struct State {
    std::size_t n;
    column x[DIM], v[DIM], a[DIM];
    column m, h, rho, drho_dt, pressure, du_dt, energy;
    Workspace workspace;
};

void read_state(const char *path, State &s)
{
    std::ifstream in(path);
    std::size_t n = 0;
    int d = 0;
    if (!(in >> n >> d) || d != DIM)
        throw std::runtime_error(std::string(path) + ": cannot read the 'N d' line");
    s.n = n;
    for (int k = 0; k < DIM; ++k) s.x[k].resize(n), s.v[k].resize(n), s.a[k].resize(n);
    column *cols[] = {&s.m, &s.h, &s.rho, &s.drho_dt, &s.pressure, &s.du_dt, &s.energy};
    for (column *c : cols) c->resize(n);
    for (std::size_t i = 0; i < n; ++i) {
        for (int k = 0; k < DIM; ++k) in >> s.x[k][i];
        for (int k = 0; k < DIM; ++k) in >> s.v[k][i];
        if (!(in >> s.m[i] >> s.h[i]))
            throw std::runtime_error(std::string(path) + ": cannot read particle " +
                                     std::to_string(i));
    }
}

// a, rho, ... of the current (x, v); throws with the model's error string on failure.
void evaluate(State &s)
{
    MODEL(particles) p = MODEL(particles)();
    p.n = s.n;
    p.x = s.x[0].data(), p.vx = s.v[0].data(), p.ax = s.a[0].data();
#if DIM >= 2
    p.y = s.x[1].data(), p.vy = s.v[1].data(), p.ay = s.a[1].data();
#endif
#if DIM >= 3
    p.z = s.x[2].data(), p.vz = s.v[2].data(), p.az = s.a[2].data();
#endif
    p.m = s.m.data(), p.h = s.h.data(), p.rho = s.rho.data(), p.drho_dt = s.drho_dt.data();
    p.energy = s.energy.data();
#if MODEL_HAS_PRESSURE
    p.pressure = s.pressure.data(), p.du_dt = s.du_dt.data();
#endif
    MODEL(options) opt = MODEL(options)();
    opt.num_threads = 1;
    opt.workspace = s.workspace.ws;
    std::size_t bad = static_cast<std::size_t>(-1);
    int code = MODEL(evaluate)(&p, &opt, &bad);
    if (code != MODEL_C(OK)) {
        std::string msg = std::string(MODEL_STR(MODEL_NAME)) + "_evaluate: " +
                          MODEL(error_string)(code) + " (code " + std::to_string(code);
        if (bad != static_cast<std::size_t>(-1)) msg += ", particle " + std::to_string(bad);
        throw std::runtime_error(msg + ")");
    }
}

void kick(State &s, double dt)
{
    for (int k = 0; k < DIM; ++k)
        for (std::size_t i = 0; i < s.n; ++i) s.v[k][i] += 0.5 * dt * s.a[k][i];
}

}  // namespace

int main(int argc, char **argv)
{
    if (argc < 2) {
        std::fprintf(stderr, "usage: %s STATE.txt [DT [STEPS]]\n", argv[0]);
        return 2;
    }
    if (MODEL_C(ABI_CHECK)() != MODEL_C(OK)) { // the library linked is not this header's
        std::fprintf(stderr, "%s\n", MODEL(error_string)(MODEL_C(ERR_ABI_MISMATCH)));
        return 1;
    }
    const double dt = argc > 2 ? std::atof(argv[2]) : 1e-3;
    const int steps = argc > 3 ? std::atoi(argv[3]) : 20;
    try {
        State s;
        read_state(argv[1], s);
        evaluate(s);
        for (int step = 0; step < steps; ++step) {
            kick(s, dt);
            for (int k = 0; k < DIM; ++k)
                for (std::size_t i = 0; i < s.n; ++i) s.x[k][i] += dt * s.v[k][i];
            evaluate(s);
            kick(s, dt);
        }
        evaluate(s);
        for (std::size_t i = 0; i < s.n; ++i) {
            std::printf("particle %lu", static_cast<unsigned long>(i));
            for (int k = 0; k < DIM; ++k) std::printf(" %.17g", s.x[k][i]);
            for (int k = 0; k < DIM; ++k) std::printf(" %.17g", s.v[k][i]);
            std::printf(" %.17g", s.rho[i]);
            for (int k = 0; k < DIM; ++k) std::printf(" %.17g", s.a[k][i]);
            std::printf("\n");
        }
        std::printf("momentum");
        for (int k = 0; k < DIM; ++k) {
            double total = 0.0;
            for (std::size_t i = 0; i < s.n; ++i) total += s.m[i] * s.v[k][i];
            std::printf(" %.17g", total);
        }
        std::printf("\n");
    } catch (const std::exception &e) {
        std::fprintf(stderr, "error: %s\n", e.what());
        return 1;
    }
    return 0;
}
