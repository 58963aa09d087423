// The compiled planning core of omnifleet: grid graph, BFS distance tables, PIBT, LaCAM* with the
// LaCAM3 improvements (swap manoeuvre, space-utilisation guidance, Monte-Carlo configuration
// generation, iterative refinement by SIPP). No Python here: bindings.cpp wraps it.
//
// References (implemented from the papers and read against Kei18/lacam3, MIT licence):
//  Okumura, "LaCAM: Search-Based Algorithm for Quick Multi-Agent Pathfinding", AAAI 2023.
//  Okumura, "Improving LaCAM for Scalable Eventually Optimal Multi-Agent Pathfinding", IJCAI 2023.
//  Okumura, "Engineering LaCAM*: Towards Real-Time, Large-Scale, and Near-Optimal Multi-Agent
//  Pathfinding", AAMAS 2024.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace ofn {

// Deadlines are absolute readings of one clock: this process's CPU time or a monotonic wall clock
// (the same clocks as Python's time.process_time and time.perf_counter).
struct Clock {
  bool cpu = false;
  double now() const;
};

struct Deadline {
  Clock clock;
  double at;
  bool expired() const { return clock.now() >= at; }
};

// 4-connected grid; vertices are flat cell indices row * width + col; neighbours in CSR form in the
// order of omnifleet_core's Grid.neighbour_table (+x, -x, +y, -y).
struct Graph {
  int width = 0, height = 0, cells = 0;
  std::vector<uint8_t> free;
  std::vector<int> offset, adj;
  Graph(const uint8_t *free_cells, int width, int height);
  int degree(int v) const { return offset[v + 1] - offset[v]; }
  const int *nb(int v) const { return adj.data() + offset[v]; }
};

// BFS distances from `source` to every cell (-1 unreachable) into `out` (cells entries).
void bfs(const Graph &g, int source, int32_t *out, std::vector<int> &queue);

using Config = std::vector<int>;

struct Options {
  bool swap = true;          // PIBT's swap manoeuvre
  bool scatter = true;       // space-utilisation guidance (SUO) for PIBT
  int scatter_margin = 10;   // SUO: allowed detour over the shortest path
  int pibt_num = 1;          // Monte-Carlo: PIBT runs per successor, best f kept (1 before the first solution)
  int pibt_num_star = 2;     // ... after the first solution
  bool star = true;          // LaCAM*: keep searching after the first solution (anytime)
  bool refiner = true;       // iterative refinement of the best solution (SIPP on agent groups)
  double refine_share = 0.9; // fraction of the time after the first solution given to the refiner
  double random_insert_init = 0.1;  // LaCAM*: probability to re-insert the start node on a known config
  double random_insert_open = 0.01; // LaCAM*: probability to expand a random OPEN node
};

struct Result {
  bool solved = false;
  bool exhausted = false;   // the search space was exhausted: no plan (without a plan) / optimal (with one)
  std::vector<Config> configs;  // the plan, one configuration per timestep
  long iterations = 0;
  long configurations = 0;
  double first_solution_s = -1;  // since the call, on the call's clock
  long first_loss = -1;          // sum of loss (the search's cost) of the first solution
  long first_soc = -1;           // sum of costs (final arrival times) of the first solution
  long refine_rounds = 0;
  long refine_improvements = 0;
  double scatter_s = 0;           // computing the space-utilisation paths
  double teardown_s = 0;          // freeing the search graph after the search
  std::string stop;
};

// LaCAM*: a plan from `starts` to `goals` (flat indices), or none by `deadline`. With star, the search
// and the refiner improve the plan for `refine_s` seconds after the first one (never past the deadline).
Result lacam(const Graph &g, const std::vector<int> &starts, const std::vector<int> &goals,
             const Deadline &deadline, double refine_s, unsigned seed, const Options &opt);

// Lifelong one-step PIBT (omnifleet_core.planning.lifelong.LifelongPlanner's rules: priorities by the
// steps since an agent got its goal, no swap manoeuvre, idle agents only make room). Keep one object for
// a run: the distance tables to the goal cells seen and each agent's priority persist between steps.
class Lifelong {
 public:
  Lifelong(const uint8_t *free_cells, int width, int height, unsigned seed);
  ~Lifelong();
  // q_from: each agent's cell (distinct free cells); goals: each agent's goal cell, -1 for an idle agent.
  // Fills q_to with the next cells; false if PIBT could not complete the step (then q_to = q_from).
  bool step(const std::vector<int> &q_from, const std::vector<int> &goals, std::vector<int> &q_to);
  void prefetch(const std::vector<int> &goals);  // make the distance tables to these cells now
  const Graph &graph() const;
  size_t tables() const;  // distance tables kept

 private:
  struct Impl;
  std::unique_ptr<Impl> impl;
};

}  // namespace ofn
