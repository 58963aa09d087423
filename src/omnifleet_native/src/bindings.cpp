// Python bindings of the planning core (module omnifleet_native._core); omnifleet_core.planning.native is
// the only caller. The GIL is released while the core runs.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <memory>
#include <stdexcept>

#include "core.hpp"

namespace py = pybind11;

namespace {

ofn::Graph make_graph(py::array_t<uint8_t, py::array::c_style | py::array::forcecast> free_cells, int width,
                      int height) {
  if (width <= 0 || height <= 0 || free_cells.size() != (py::ssize_t)width * height)
    throw std::invalid_argument("free_cells must hold width * height cells");
  return ofn::Graph(free_cells.data(), width, height);
}

void check_cells(const ofn::Graph &g, const std::vector<int> &cells, const char *what) {
  for (int v : cells)
    if (v < 0 || v >= g.cells || !g.free[v])
      throw std::invalid_argument(std::string(what) + ": cell " + std::to_string(v) + " is not a free cell");
}

py::array_t<int32_t> bfs_tables(py::array_t<uint8_t, py::array::c_style | py::array::forcecast> free_cells,
                                int width, int height, const std::vector<int> &sources) {
  const ofn::Graph g = make_graph(free_cells, width, height);
  check_cells(g, sources, "sources");
  py::array_t<int32_t> out({(py::ssize_t)sources.size(), (py::ssize_t)g.cells});
  int32_t *data = out.mutable_data();
  {
    py::gil_scoped_release release;
    std::vector<int> queue;
    for (size_t k = 0; k < sources.size(); ++k) ofn::bfs(g, sources[k], data + k * (size_t)g.cells, queue);
  }
  return out;
}

py::dict lacam(py::array_t<uint8_t, py::array::c_style | py::array::forcecast> free_cells, int width, int height,
               const std::vector<int> &starts, const std::vector<int> &goals, double budget_s, double refine_s,
               bool cpu_clock, unsigned seed, const py::dict &options) {
  const ofn::Graph g = make_graph(free_cells, width, height);
  if (starts.size() != goals.size()) throw std::invalid_argument("starts and goals differ in length");
  check_cells(g, starts, "starts");
  check_cells(g, goals, "goals");
  ofn::Options opt;
  for (auto item : options) {
    const std::string key = py::str(item.first);
    if (key == "swap") opt.swap = item.second.cast<bool>();
    else if (key == "scatter") opt.scatter = item.second.cast<bool>();
    else if (key == "scatter_margin") opt.scatter_margin = item.second.cast<int>();
    else if (key == "pibt_num") opt.pibt_num = item.second.cast<int>();
    else if (key == "pibt_num_star") opt.pibt_num_star = item.second.cast<int>();
    else if (key == "star") opt.star = item.second.cast<bool>();
    else if (key == "refiner") opt.refiner = item.second.cast<bool>();
    else if (key == "refine_share") opt.refine_share = item.second.cast<double>();
    else throw std::invalid_argument("unknown LaCAM option '" + key + "'");
  }
  ofn::Result r;
  {
    py::gil_scoped_release release;
    ofn::Clock clock{cpu_clock};
    const double t0 = clock.now();
    ofn::Deadline deadline{clock, t0 + budget_s};
    r = ofn::lacam(g, starts, goals, deadline, refine_s, seed, opt);
  }
  py::dict out;
  out["solved"] = r.solved;
  out["exhausted"] = r.exhausted;
  out["iterations"] = r.iterations;
  out["configurations"] = r.configurations;
  out["first_solution_s"] = r.first_solution_s;
  out["first_loss"] = r.first_loss;
  out["first_sum_of_costs"] = r.first_soc;
  out["refine_rounds"] = r.refine_rounds;
  out["refine_improvements"] = r.refine_improvements;
  out["scatter_s"] = r.scatter_s;
  out["teardown_s"] = r.teardown_s;
  out["stop"] = r.stop;
  const py::ssize_t T = (py::ssize_t)r.configs.size(), N = (py::ssize_t)starts.size();
  py::array_t<int32_t> configs({T, N});
  int32_t *data = configs.mutable_data();
  for (py::ssize_t t = 0; t < T; ++t)
    for (py::ssize_t i = 0; i < N; ++i) data[t * N + i] = r.configs[t][i];
  out["configs"] = configs;
  return out;
}

// The lifelong planner over one grid (cells checked at every step: a bad cell is a ValueError, never a
// read out of the tables).
class Lifelong {
 public:
  Lifelong(py::array_t<uint8_t, py::array::c_style | py::array::forcecast> free_cells, int width, int height,
           unsigned seed) {
    if (width <= 0 || height <= 0 || free_cells.size() != (py::ssize_t)width * height)
      throw std::invalid_argument("free_cells must hold width * height cells");
    core_ = std::make_unique<ofn::Lifelong>(free_cells.data(), width, height, seed);
  }

  py::tuple step(const std::vector<int> &positions, const std::vector<int> &goals) {
    if (positions.size() != goals.size())
      throw std::invalid_argument("goals: " + std::to_string(goals.size()) + " given for " +
                                  std::to_string(positions.size()) + " agents");
    const ofn::Graph &g = core_->graph();
    check_cells(g, positions, "positions");
    std::vector<char> seen(g.cells, 0);
    for (int v : positions) {
      if (seen[v]) throw std::invalid_argument("positions: two agents in cell " + std::to_string(v));
      seen[v] = 1;
    }
    for (int v : goals)
      if (v != -1 && (v < 0 || v >= g.cells || !g.free[v]))
        throw std::invalid_argument("goals: cell " + std::to_string(v) + " is not a free cell (or -1)");
    std::vector<int> next;
    bool ok;
    {
      py::gil_scoped_release release;
      ok = core_->step(positions, goals, next);
    }
    return py::make_tuple(ok, next);
  }

  void prefetch(const std::vector<int> &goals) {
    check_cells(core_->graph(), goals, "goals");
    py::gil_scoped_release release;
    core_->prefetch(goals);
  }

  size_t tables() const { return core_->tables(); }

 private:
  std::unique_ptr<ofn::Lifelong> core_;
};

}  // namespace

PYBIND11_MODULE(_core, m) {
  m.doc() = "omnifleet's compiled planning core (C++17): BFS tables, PIBT, LaCAM* with refinement";
  m.attr("SOURCE_HASH") = OMNIFLEET_NATIVE_SOURCE_HASH;
  m.def("bfs_tables", &bfs_tables, py::arg("free_cells"), py::arg("width"), py::arg("height"), py::arg("sources"),
        "BFS distances (int32, -1 unreachable) from each source cell to every cell: array (sources, cells).");
  m.def("lacam", &lacam, py::arg("free_cells"), py::arg("width"), py::arg("height"), py::arg("starts"),
        py::arg("goals"), py::arg("budget_s"), py::arg("refine_s"), py::arg("cpu_clock"), py::arg("seed"),
        py::arg("options") = py::dict(),
        "LaCAM* from starts to goals (flat cell indices) within budget_s seconds on the process CPU clock "
        "(cpu_clock) or the monotonic wall clock; after the first solution it improves the plan for up to "
        "refine_s more seconds. Returns a dict with 'solved', 'configs' (T, N) and search statistics.");
  py::class_<Lifelong>(m, "Lifelong", "Lifelong one-step PIBT on one grid (flat cell indices)")
      .def(py::init<py::array_t<uint8_t, py::array::c_style | py::array::forcecast>, int, int, unsigned>(),
           py::arg("free_cells"), py::arg("width"), py::arg("height"), py::arg("seed"))
      .def("step", &Lifelong::step, py::arg("positions"), py::arg("goals"),
           "(ok, next cells) for agents at positions with goals (-1 = idle); ok false: PIBT could not complete "
           "the step and every agent waits")
      .def("prefetch", &Lifelong::prefetch, py::arg("goals"), "make the distance tables to these cells now")
      .def_property_readonly("tables", &Lifelong::tables, "distance tables kept");
}
