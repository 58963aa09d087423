// See core.hpp. Single-threaded on purpose: the caller's time limit is measured on this process's
// CPU clock in the benchmark, and the fleet planner shares two cores with the rest of the stack.
#include "core.hpp"

#include <time.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <climits>
#include <cstring>
#include <deque>
#include <memory>
#include <numeric>
#include <queue>
#include <random>
#include <unordered_map>
#include <unordered_set>

namespace ofn {

double Clock::now() const {
  if (cpu) {
    timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
  }
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

Graph::Graph(const uint8_t *free_cells, int w, int h)
    : width(w), height(h), cells(w * h), free(free_cells, free_cells + w * h), offset(w * h + 1, 0) {
  adj.reserve(4 * cells);
  for (int i = 0; i < cells; ++i) {
    offset[i] = (int)adj.size();
    if (!free[i]) continue;
    const int row = i / w, col = i % w;
    if (col + 1 < w && free[i + 1]) adj.push_back(i + 1);
    if (col > 0 && free[i - 1]) adj.push_back(i - 1);
    if (row + 1 < h && free[i + w]) adj.push_back(i + w);
    if (row > 0 && free[i - w]) adj.push_back(i - w);
  }
  offset[cells] = (int)adj.size();
}

void bfs(const Graph &g, int source, int32_t *out, std::vector<int> &queue) {
  std::fill(out, out + g.cells, -1);
  queue.resize(g.cells);
  size_t head = 0, tail = 0;
  out[source] = 0;
  queue[tail++] = source;
  while (head < tail) {
    const int u = queue[head++];
    const int du = out[u] + 1;
    const int *nb = g.nb(u);
    for (int k = 0, deg = g.degree(u); k < deg; ++k) {
      const int v = nb[k];
      if (out[v] < 0) {
        out[v] = du;
        queue[tail++] = v;
      }
    }
  }
}

namespace {

constexpr int NO_AGENT = -1;

// Distances of every agent's goal to every cell (an agent's goal table). Either it owns one table per
// agent (LaCAM: goals are distinct and fixed) or it points into tables kept elsewhere (the lifelong
// planner's cache: `rows` is set before each step).
struct DistTable {
  int cells;
  std::vector<int32_t> data;
  std::vector<const int32_t *> rows;  // agent -> its table
  DistTable(const Graph &g, const std::vector<int> &goals)
      : cells(g.cells), data((size_t)goals.size() * g.cells), rows(goals.size()) {
    std::vector<int> queue;
    for (size_t i = 0; i < goals.size(); ++i) {
      rows[i] = data.data() + i * (size_t)cells;
      bfs(g, goals[i], data.data() + i * (size_t)cells, queue);
    }
  }
  explicit DistTable(int cells_) : cells(cells_) {}
  DistTable(const DistTable &) = delete;  // rows point into data
  DistTable &operator=(const DistTable &) = delete;
  int get(int i, int v) const { return rows[i][v]; }
};

struct ConfigHash {
  size_t operator()(const Config &c) const {
    size_t h = c.size();
    for (int v : c) h ^= (size_t)v + 0x9e3779b97f4a7c15ULL + (h << 6) + (h >> 2);
    return h;
  }
};

float rand01(std::mt19937 &mt) { return std::uniform_real_distribution<float>(0.f, 1.f)(mt); }

// ---------------------------------------------------------------------------------------------
// Collision table: who is where when, for the space-utilisation paths and the refiner.
struct CollisionTable {
  std::vector<std::vector<std::vector<int>>> body;  // cell -> time -> agents
  std::vector<std::vector<int>> times;              // cell -> the times it is occupied, sorted (repeats kept)
  std::vector<std::vector<int>> last;               // cell -> arrival times of agents that stay there
  long collisions = 0;
  explicit CollisionTable(int cells) : body(cells), times(cells), last(cells) {}

  int cost(int from, int to, int t_from) const {
    const int t_to = t_from + 1;
    int c = 0;
    const auto &bt = body[to];
    if (t_to < (int)bt.size()) c += (int)bt[t_to].size();
    const auto &bf = body[from];
    if (t_to < (int)bf.size() && t_from < (int)bt.size())
      for (int j : bf[t_to])
        for (int k : bt[t_from])
          if (j == k) ++c;
    for (int tl : last[to])
      if (t_to > tl) ++c;
    return c;
  }
  void enroll(int i, const std::vector<int> &path) {
    if (path.empty()) return;
    const int T = (int)path.size() - 1;
    for (int t = 0; t <= T; ++t) {
      const int v = path[t];
      if (t > 0) collisions += cost(path[t - 1], v, t - 1);
      auto &b = body[v];
      if ((int)b.size() <= t) b.resize(t + 1);
      b[t].push_back(i);
      auto &ts = times[v];
      ts.insert(std::upper_bound(ts.begin(), ts.end(), t), t);
    }
    last[path.back()].push_back(T);
    const auto &b = body[path.back()];
    for (int t = T + 1; t < (int)b.size(); ++t) collisions += (long)b[t].size();
  }
  void clear(int i, const std::vector<int> &path) {
    if (path.empty()) return;
    const int T = (int)path.size() - 1;
    for (int t = 0; t <= T; ++t) {
      auto &e = body[path[t]][t];
      auto it = std::find(e.begin(), e.end(), i);
      if (it != e.end()) e.erase(it);
      auto &ts = times[path[t]];
      auto at = std::lower_bound(ts.begin(), ts.end(), t);
      if (at != ts.end() && *at == t) ts.erase(at);
      if (t > 0) collisions -= cost(path[t - 1], path[t], t - 1);
    }
    auto &l = last[path.back()];
    auto it = std::find(l.begin(), l.end(), T);
    if (it != l.end()) l.erase(it);
    const auto &b = body[path.back()];
    for (int t = T + 1; t < (int)b.size(); ++t) collisions -= (long)b[t].size();
  }
};

// ---------------------------------------------------------------------------------------------
// Space-utilisation optimisation (LaCAM3's "scatter"): every agent's shortest-ish path (detour at
// most `margin`) chosen to collide least with the others'; PIBT then prefers the next cell on it.
struct Scatter {
  std::vector<std::unordered_map<int, int>> next;  // agent -> cell -> preferred next cell

  Scatter(const Graph &g, const DistTable &D, const std::vector<int> &starts, const std::vector<int> &goals,
          int margin, const Deadline &deadline, std::mt19937 &mt) {
    const int N = (int)starts.size();
    next.resize(N);
    CollisionTable CT(g.cells);
    std::vector<std::vector<int>> paths(N), best;
    std::vector<int> parent(g.cells, -2), used;
    // node: collisions, f, -g... ordered by (collisions, f, cell)
    struct Node { int coll, f, g, v, from; };
    auto worse = [](const Node &a, const Node &b) {
      if (a.coll != b.coll) return a.coll > b.coll;
      if (a.f != b.f) return a.f > b.f;
      return a.v < b.v;
    };
    long last_collisions = LONG_MAX;
    for (int loop = 0; loop < 3; ++loop) {
      std::vector<int> order(N);
      std::iota(order.begin(), order.end(), 0);
      std::shuffle(order.begin(), order.end(), mt);
      bool expired = false;
      for (int i : order) {
        if (deadline.expired()) { expired = true; break; }
        const int s = starts[i], goal = goals[i];
        const int ub = D.get(i, s) + margin;
        CT.clear(i, paths[i]);
        std::priority_queue<Node, std::vector<Node>, decltype(worse)> open(worse);
        open.push({0, D.get(i, s), 0, s, -1});
        bool solved = false;
        while (!open.empty()) {
          Node n = open.top();
          open.pop();
          if (parent[n.v] != -2) continue;
          parent[n.v] = n.from;
          used.push_back(n.v);
          if (n.v == goal) { solved = true; break; }
          const int *nb = g.nb(n.v);
          for (int k = 0, deg = g.degree(n.v); k < deg; ++k) {
            const int u = nb[k];
            const int du = D.get(i, u);
            if (u != s && parent[u] == -2 && du + n.g + 1 <= ub)
              open.push({n.coll + CT.cost(n.v, u, n.g), n.g + 1 + du, n.g + 1, u, n.v});
          }
        }
        if (solved) {
          paths[i].clear();
          for (int v = goal; v != -1; v = parent[v]) paths[i].push_back(v);
          std::reverse(paths[i].begin(), paths[i].end());
        }
        CT.enroll(i, paths[i]);
        for (int v : used) parent[v] = -2;
        used.clear();
      }
      if (expired) {
        if (best.empty()) best = paths;  // the first round cut short: the paths made so far still guide
        break;
      }
      best = paths;
      if (CT.collisions == 0 || CT.collisions >= last_collisions) break;
      last_collisions = CT.collisions;
    }
    if (best.empty()) return;
    for (int i = 0; i < N; ++i)
      for (size_t t = 0; t + 1 < best[i].size(); ++t) next[i][best[i][t]] = best[i][t + 1];
  }
  int preferred(int i, int v) const {
    auto it = next[i].find(v);
    return it == next[i].end() ? -1 : it->second;
  }
};

// ---------------------------------------------------------------------------------------------
// PIBT (Okumura et al., AIJ 2022): one step for all agents, constrained agents fixed; with the swap
// manoeuvre of LaCAM* (IJCAI 2023).
struct PIBT {
  const Graph &g;
  const DistTable &D;
  const std::vector<int> &goals;
  const Scatter *scatter;
  bool use_swap;
  std::mt19937 mt;
  std::vector<int> occ_now, occ_next;
  std::vector<float> tie;
  std::vector<std::array<int, 5>> cand;

  PIBT(const Graph &g_, const DistTable &D_, const std::vector<int> &goals_, const Scatter *sc, bool swap,
       unsigned seed)
      : g(g_), D(D_), goals(goals_), scatter(sc), use_swap(swap), mt(seed), occ_now(g_.cells, NO_AGENT),
        occ_next(g_.cells, NO_AGENT), tie(g_.cells, 0.f), cand(goals_.size()) {}

  // Q_to: -1 for free agents, a cell for constrained ones; filled in on success.
  bool step(const Config &Q_from, Config &Q_to, const std::vector<int> &order) {
    const int N = (int)Q_from.size();
    bool ok = true;
    for (int i = 0; i < N; ++i) {
      occ_now[Q_from[i]] = i;
      if (Q_to[i] >= 0) {
        if (occ_next[Q_to[i]] != NO_AGENT) { ok = false; break; }
        const int j = occ_now[Q_to[i]];
        if (j != NO_AGENT && j != i && Q_to[j] == Q_from[i]) { ok = false; break; }
        occ_next[Q_to[i]] = i;
      }
    }
    if (ok)
      for (int i : order)
        if (Q_to[i] < 0 && !plan(i, Q_from, Q_to)) { ok = false; break; }
    for (int i = 0; i < N; ++i) {
      occ_now[Q_from[i]] = NO_AGENT;
      if (Q_to[i] >= 0) occ_next[Q_to[i]] = NO_AGENT;
    }
    return ok;
  }

  bool plan(int i, const Config &Q_from, Config &Q_to) {
    const int here = Q_from[i];
    const int K = g.degree(here);
    const int *nb = g.nb(here);
    auto &C = cand[i];
    const int pref = scatter ? scatter->preferred(i, here) : -1;
    for (int k = 0; k < K; ++k) {
      C[k] = nb[k];
      tie[nb[k]] = rand01(mt);
    }
    C[K] = here;
    tie[here] = rand01(mt);
    std::sort(C.begin(), C.begin() + K + 1, [&](int v, int u) {
      if (v == pref) return u != pref;
      if (u == pref) return false;
      return D.get(i, v) + tie[v] < D.get(i, u) + tie[u];
    });
    int swap_agent = NO_AGENT;
    if (use_swap) {
      swap_agent = swap_required_and_possible(i, Q_from, Q_to);
      if (swap_agent != NO_AGENT) std::reverse(C.begin(), C.begin() + K + 1);
    }
    for (int k = 0; k <= K; ++k) {
      const int u = C[k];
      if (occ_next[u] != NO_AGENT) continue;
      const int j = occ_now[u];
      if (j != NO_AGENT && Q_to[j] == here) continue;
      occ_next[u] = i;
      Q_to[i] = u;
      if (j != NO_AGENT && u != here && Q_to[j] < 0 && !plan(j, Q_from, Q_to)) continue;
      if (use_swap && k == 0 && swap_agent != NO_AGENT && Q_to[swap_agent] < 0 && occ_next[here] == NO_AGENT) {
        occ_next[here] = swap_agent;
        Q_to[swap_agent] = here;
      }
      return true;
    }
    occ_next[here] = i;
    Q_to[i] = here;
    return false;
  }

  int swap_required_and_possible(int i, const Config &Q_from, const Config &Q_to) {
    const int best = cand[i][0];
    const int j = occ_now[best];
    if (j != NO_AGENT && j != i && Q_to[j] < 0 && swap_required(i, j, Q_from[i], Q_from[j]) &&
        swap_possible(Q_from[j], Q_from[i]))
      return j;
    if (best != Q_from[i]) {  // clear operation (push and swap)
      const int *nb = g.nb(Q_from[i]);
      for (int k = 0, deg = g.degree(Q_from[i]); k < deg; ++k) {
        const int a = occ_now[nb[k]];
        if (a != NO_AGENT && best != Q_from[a] && swap_required(a, i, Q_from[i], best) &&
            swap_possible(best, Q_from[i]))
          return a;
      }
    }
    return NO_AGENT;
  }

  // ways on from `v` other than `came`, not counting dead ends where an agent sits on its goal
  int side_exits(int v, int came, int &one) const {
    int n = 0;
    const int *nb = g.nb(v);
    for (int k = 0, deg = g.degree(v); k < deg; ++k) {
      const int u = nb[k];
      if (u == came) continue;
      const int a = occ_now[u];
      if (g.degree(u) == 1 && a != NO_AGENT && goals[a] == u) continue;
      ++n;
      one = u;
    }
    return n;
  }

  bool swap_required(int pusher, int puller, int v_pusher, int v_puller) const {
    int steps = 0;
    while (D.get(pusher, v_puller) < D.get(pusher, v_pusher) && steps++ < g.cells) {
      int nxt = -1;
      const int n = side_exits(v_puller, v_pusher, nxt);
      if (n >= 2) return false;
      if (n <= 0) break;
      v_pusher = v_puller;
      v_puller = nxt;
    }
    return D.get(puller, v_pusher) < D.get(puller, v_puller) &&
           (D.get(pusher, v_pusher) == 0 || D.get(pusher, v_puller) < D.get(pusher, v_pusher));
  }

  bool swap_possible(int v_pusher, int v_puller) const {
    const int origin = v_pusher;
    int steps = 0;
    while (v_puller != origin && steps++ < g.cells) {
      int nxt = -1;
      const int n = side_exits(v_puller, v_pusher, nxt);
      if (n >= 2) return true;
      if (n <= 0) return false;
      v_pusher = v_puller;
      v_puller = nxt;
    }
    return false;
  }
};

// ---------------------------------------------------------------------------------------------
// SIPP minimising the final arrival time at the goal against a collision table, with an upper bound
// on f: the refiner's single-agent planner.
std::vector<int> sipp(const Graph &g, int i, int s, int goal, const DistTable &D, const CollisionTable &CT,
                      const Deadline &deadline, int f_upper) {
  using SI = std::pair<int, int>;
  std::unordered_map<int, std::vector<SI>> table;
  auto intervals = [&](int v) -> const std::vector<SI> & {
    auto it = table.find(v);
    if (it != table.end()) return it->second;
    auto &out = table[v];
    const auto &el = CT.last[v];
    const int t_last = el.empty() ? INT_MAX : *std::min_element(el.begin(), el.end());
    int start = 0;
    for (int t : CT.times[v]) {  // occupied times, sorted
      if (start <= t - 1) out.push_back({start, t - 1});
      start = t + 1;
      if (t_last == t) break;
    }
    if (t_last == INT_MAX) out.push_back({start, INT_MAX - 1});
    return out;
  };
  struct Node { int id, t0, t1, v, t, g, f, parent; };
  std::vector<Node> nodes;
  std::vector<int> path;
  const auto &goal_si = intervals(goal);
  if (goal_si.empty()) return path;
  const int t_goal_after = goal_si.back().first - 1;
  const auto &start_si = intervals(s);
  if (start_si.empty()) return path;
  auto worse = [&](int a, int b) {
    const Node &x = nodes[a], &y = nodes[b];
    if (x.f != y.f) return x.f > y.f;
    if (x.g != y.g) return x.g < y.g;
    if (x.t0 != y.t0) return x.t0 > y.t0;
    return x.id < y.id;
  };
  std::priority_queue<int, std::vector<int>, decltype(worse)> open(worse);
  struct Key { int v, t0; bool operator==(const Key &o) const { return v == o.v && t0 == o.t0; } };
  struct KeyHash { size_t operator()(const Key &k) const { return (size_t)k.v * 1000003u ^ (size_t)k.t0; } };
  std::unordered_map<Key, int, KeyHash> best_g;
  nodes.push_back({0, start_si[0].first, start_si[0].second, s, 0, 0, D.get(i, s), -1});
  open.push(0);
  long expansions = 0;
  while (!open.empty()) {
    if ((++expansions & 255) == 0 && deadline.expired()) break;
    const int ni = open.top();
    open.pop();
    const Node n = nodes[ni];
    auto it = best_g.find({n.v, n.t0});
    if (it != best_g.end() && it->second <= n.g) continue;
    best_g[{n.v, n.t0}] = n.g;
    if (n.v == goal && n.t > t_goal_after) {
      int cur = ni;
      for (int t = n.t; t >= 0; --t) {
        path.push_back(nodes[cur].v);
        if (t == nodes[cur].t) cur = nodes[cur].parent;
      }
      std::reverse(path.begin(), path.end());
      break;
    }
    const int *nb = g.nb(n.v);
    for (int k = 0, deg = g.degree(n.v); k < deg; ++k) {
      const int u = nb[k];
      for (const auto &si : intervals(u)) {
        if (si.first > n.t1 + 1) break;
        if (si.second <= n.t0) continue;
        int t_arrive = INT_MAX;
        const int lo = std::max(n.t, si.first - 1), hi = std::min(n.t1, si.second - 1);
        for (int t = lo; t <= hi; ++t)
          if (CT.cost(n.v, u, t) == 0) { t_arrive = t + 1; break; }
        if (t_arrive == INT_MAX) continue;
        const int gv = t_arrive;  // cost = arrival time: the sum of costs that plan_paths reports
        const int fv = gv + D.get(i, u);
        if (fv > f_upper) continue;
        auto e = best_g.find({u, si.first});
        if (e != best_g.end() && gv >= e->second) continue;
        nodes.push_back({(int)nodes.size(), si.first, si.second, u, t_arrive, gv, fv, ni});
        open.push((int)nodes.size() - 1);
      }
    }
  }
  return path;
}

// a path trimmed to its final arrival: its cost is its length
int path_cost(const std::vector<int> &p) { return (int)p.size() - 1; }

// One round of iterative refinement (LaCAM3): agents in random groups; a group is re-planned one by
// one with SIPP around everyone else and kept when its sum of costs does not grow. At the deadline
// the round ends early with the groups done so far.
std::vector<Config> refine(const Graph &g, const std::vector<int> &starts, const std::vector<int> &goals,
                           const DistTable &D, const std::vector<Config> &plan, const Deadline &deadline,
                           std::mt19937 &mt) {
  const int N = (int)starts.size();
  const int T = (int)plan.size();
  std::vector<std::vector<int>> paths(N);
  for (int i = 0; i < N; ++i) {
    int end = T;
    while (end > 1 && plan[end - 1][i] == goals[i] && plan[end - 2][i] == goals[i]) --end;
    paths[i].resize(end);
    for (int t = 0; t < end; ++t) paths[i][t] = plan[t][i];
  }
  CollisionTable CT(g.cells);
  for (int i = 0; i < N; ++i) CT.enroll(i, paths[i]);
  std::vector<int> order(N);
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), mt);
  const int group = std::max(1, std::min(std::uniform_int_distribution<int>(1, 30)(mt), N / 4));
  for (int k = 0; (k + 1) * group <= N; ++k) {
    if (deadline.expired()) break;  // every group so far is kept or restored: the paths stay a plan
    int old_cost = 0, new_cost = 0;
    for (int a = 0; a < group; ++a) {
      const int i = order[k * group + a];
      old_cost += path_cost(paths[i]);
      CT.clear(i, paths[i]);
    }
    std::vector<std::vector<int>> fresh(group);
    bool ok = true;
    for (int a = 0; a < group; ++a) {
      const int i = order[k * group + a];
      fresh[a] = sipp(g, i, starts[i], goals[i], D, CT, deadline, old_cost - new_cost - 1);
      if (fresh[a].empty()) { ok = false; break; }
      new_cost += path_cost(fresh[a]);
      CT.enroll(i, fresh[a]);
    }
    for (int a = 0; a < group; ++a) {
      const int i = order[k * group + a];
      if (ok && new_cost <= old_cost) {
        paths[i] = fresh[a];
      } else {
        if (!fresh[a].empty()) CT.clear(i, fresh[a]);
        CT.enroll(i, paths[i]);
      }
    }
  }
  int makespan = 0;
  for (auto &p : paths) makespan = std::max(makespan, (int)p.size() - 1);
  std::vector<Config> out(makespan + 1, Config(N));
  for (int t = 0; t <= makespan; ++t)
    for (int i = 0; i < N; ++i) out[t][i] = paths[i][std::min(t, (int)paths[i].size() - 1)];
  return out;
}

// ---------------------------------------------------------------------------------------------
// LaCAM*: high-level nodes are configurations, each with a breadth-first tree of low-level
// constraints; PIBT generates a successor under each constraint set.
struct LNode {  // "agent who goes to cell where", chained to its parent's constraints; kept in an arena
  const LNode *parent;
  int who, where, depth;
};

struct HNode {
  Config C;
  HNode *parent;
  std::vector<HNode *> neighbor;
  long g, h, f;
  std::vector<float> priorities;
  std::vector<int> order;
  std::vector<const LNode *> tree;  // breadth-first queue of constraint sets, from tree_head on
  size_t tree_head = 0;
};

// Freeing the search graph costs about 1.2-1.5 us per configuration (measured: 30204 in 0.037 s CPU on
// warehouse-10-20-10-2-1 with 100 agents); the search keeps twice that in hand before its deadline.
constexpr double TEARDOWN_PER_NODE_S = 2e-6;
// ... and its distance tables: 0.07 s for 2000 agents x 39 k cells (warehouse-20-40-10-2-2).
constexpr double TABLE_TEARDOWN_PER_ENTRY_S = 1.5e-9;
// A refinement round past its deadline still frees its collision table (agents x timesteps entries):
// measured 0.2 s over an 8 s limit for 2000 agents x 500 steps on warehouse-20-40-10-2-2, so it ends
// 0.2 us per entry early.
constexpr double REFINE_TEARDOWN_PER_ENTRY_S = 2e-7;

struct Planner {
  const Graph &G;
  const std::vector<int> &starts, &goals;
  const Deadline &deadline;
  double refine_s, refine_deadline;
  const Options &opt;
  const int N;
  std::mt19937 mt;
  DistTable D;
  std::unique_ptr<Scatter> scatter;
  std::vector<std::unique_ptr<PIBT>> pibts;
  std::unordered_map<Config, HNode *, ConfigHash> explored;
  std::deque<HNode *> open;
  std::deque<HNode> storage;
  std::deque<LNode> lnodes;
  HNode *H_init = nullptr, *H_goal = nullptr;
  Config goal_cfg;
  Result res;
  double t_start;

  Planner(const Graph &g, const std::vector<int> &s, const std::vector<int> &gl, const Deadline &dl, double rd,
          unsigned seed, const Options &o)
      : G(g), starts(s), goals(gl), deadline(dl), refine_s(rd), refine_deadline(dl.at), opt(o), N((int)s.size()), mt(seed),
        D(g, gl), goal_cfg(gl) {}

  long heuristic(const Config &Q) const {
    long c = 0;
    for (int i = 0; i < N; ++i) c += D.get(i, Q[i]);
    return c;
  }
  long edge_cost(const Config &a, const Config &b) const {
    long c = 0;
    for (int i = 0; i < N; ++i)
      if (a[i] != goals[i] || b[i] != goals[i]) ++c;
    return c;
  }

  HNode *make_node(const Config &Q, HNode *parent, long g) {
    storage.emplace_back();
    HNode *H = &storage.back();
    H->C = Q;
    H->parent = parent;
    H->g = g;
    H->h = heuristic(Q);
    H->f = H->g + H->h;
    H->priorities.resize(N);
    H->order.resize(N);
    lnodes.push_back({nullptr, -1, -1, 0});
    H->tree.push_back(&lnodes.back());
    if (parent) {
      H->neighbor.push_back(parent);
      parent->neighbor.push_back(H);
    }
    for (int i = 0; i < N; ++i) {
      if (!parent) H->priorities[i] = (float)D.get(i, Q[i]) / (float)G.cells;
      else if (D.get(i, Q[i]) != 0) H->priorities[i] = parent->priorities[i] + 1;
      else H->priorities[i] = parent->priorities[i] - (int)parent->priorities[i];
    }
    std::iota(H->order.begin(), H->order.end(), 0);
    std::stable_sort(H->order.begin(), H->order.end(),
                     [&](int a, int b) { return H->priorities[a] > H->priorities[b]; });
    explored[Q] = H;
    return H;
  }

  // next low-level node of H, expanding the constraint tree one level
  const LNode *next_constraint(HNode *H) {
    if (H->tree_head >= H->tree.size()) {
      std::vector<const LNode *>().swap(H->tree);
      H->tree_head = 0;
      return nullptr;
    }
    const LNode *L = H->tree[H->tree_head++];
    if (L->depth < N) {
      const int i = H->order[L->depth];
      const int here = H->C[i];
      int cands[5];
      int K = G.degree(here);
      std::copy(G.nb(here), G.nb(here) + K, cands);
      cands[K++] = here;
      std::shuffle(cands, cands + K, mt);
      for (int k = 0; k < K; ++k) {
        lnodes.push_back({L, i, cands[k], L->depth + 1});
        H->tree.push_back(&lnodes.back());
      }
    }
    return L;
  }

  bool successor(HNode *H, const LNode &L, Config &out) {
    const int runs = H_goal ? opt.pibt_num_star : opt.pibt_num;
    long best_f = LONG_MAX;
    Config Q(N);
    for (int k = 0; k < std::max(1, runs) && k < (int)pibts.size(); ++k) {
      std::fill(Q.begin(), Q.end(), -1);
      for (const LNode *c = &L; c->depth > 0; c = c->parent) Q[c->who] = c->where;
      if (!pibts[k]->step(H->C, Q, H->order)) continue;
      const long f = edge_cost(H->C, Q) + heuristic(Q);
      if (f < best_f) {
        best_f = f;
        out = Q;
      }
    }
    return best_f < LONG_MAX;
  }

  // LaCAM*: H_to reached from H_from again; propagate cheaper costs (Dijkstra over known edges)
  void rewrite(HNode *from, HNode *to) {
    if (std::find(from->neighbor.begin(), from->neighbor.end(), to) == from->neighbor.end())
      from->neighbor.push_back(to);
    if (std::find(to->neighbor.begin(), to->neighbor.end(), from) == to->neighbor.end())
      to->neighbor.push_back(from);
    std::queue<HNode *> q;
    q.push(from);
    while (!q.empty()) {
      HNode *a = q.front();
      q.pop();
      for (HNode *b : a->neighbor) {
        const long gv = a->g + edge_cost(a->C, b->C);
        if (gv < b->g) {
          b->g = gv;
          b->f = b->g + b->h;
          b->parent = a;
          q.push(b);
          if (H_goal && b->f < H_goal->f) open.push_front(b);
        }
      }
    }
  }

  std::vector<Config> backtrack(HNode *H) const {
    std::vector<Config> plan;
    for (; H; H = H->parent) plan.push_back(H->C);
    std::reverse(plan.begin(), plan.end());
    return plan;
  }

  // insert a refined plan's configurations into the search graph (costs propagate by rewrite)
  void apply(const std::vector<Config> &plan) {
    if (plan.empty()) return;
    HNode *from = explored[plan[0]];
    for (size_t t = 1; t < plan.size(); ++t) {
      auto it = explored.find(plan[t]);
      HNode *to;
      if (it != explored.end()) {
        to = it->second;
        rewrite(from, to);
      } else {
        to = make_node(plan[t], from, from->g + edge_cost(from->C, plan[t]));
        open.push_front(to);
      }
      from = to;
    }
  }

  long sum_of_costs(const std::vector<Config> &plan) const {
    long c = 0;
    for (int i = 0; i < N; ++i) {
      int t = (int)plan.size() - 1;
      while (t > 0 && plan[t - 1][i] == goals[i]) --t;
      c += t;
    }
    return c;
  }

  // The search's cost is the sum of loss (LaCAM*'s edge costs); the plan returned is the one of least
  // sum of costs seen, from the search (when its goal node got cheaper) or from the refiner.
  std::vector<Config> best_plan;
  long best_soc = LONG_MAX, goal_g_seen = LONG_MAX;

  void take_search_plan() {
    if (!H_goal || H_goal->g >= goal_g_seen) return;
    goal_g_seen = H_goal->g;
    auto plan = backtrack(H_goal);
    const long soc = sum_of_costs(plan);
    if (soc < best_soc) {
      best_soc = soc;
      best_plan = std::move(plan);
    }
  }

  double elapsed() const { return deadline.clock.now() - t_start; }

  Result run() {
    t_start = deadline.clock.now();
    if (opt.scatter) {
      const double t0 = deadline.clock.now();
      Deadline half{deadline.clock, t0 + (deadline.at - t0) / 2};
      scatter = std::make_unique<Scatter>(G, D, starts, goals, opt.scatter_margin, half, mt);
      res.scatter_s = deadline.clock.now() - t0;
    }
    const int n_pibt = std::max(1, std::max(opt.pibt_num, opt.star ? opt.pibt_num_star : 1));
    for (int k = 0; k < n_pibt; ++k)
      pibts.emplace_back(new PIBT(G, D, goals, scatter.get(), opt.swap, (unsigned)(mt() + k)));
    H_init = make_node(starts, nullptr, 0);
    open.push_front(H_init);
    const double table_teardown = TABLE_TEARDOWN_PER_ENTRY_S * (double)N * (double)G.cells;
    double search_time = 0, refine_time = 0;
    double slice_start = 0;
    while (!open.empty()) {
      ++res.iterations;
      const double t = deadline.clock.now();
      // stop early enough that freeing the search graph fits in the limit too
      const double reserve = TEARDOWN_PER_NODE_S * (double)storage.size() + table_teardown;
      if (t >= deadline.at - reserve) { res.stop = "deadline"; break; }
      if (H_goal) {
        if (t >= refine_deadline - reserve) { res.stop = "refine time"; break; }
        // iterative refinement, interleaved with the search by CPU share
        search_time += t - slice_start;
        if (opt.refiner && refine_time <= search_time * opt.refine_share / (1 - opt.refine_share)) {
          take_search_plan();
          // the round ends early enough for freeing its collision table too
          Deadline rd{deadline.clock, refine_deadline - reserve -
                                          REFINE_TEARDOWN_PER_ENTRY_S * (double)N * (double)best_plan.size()};
          auto better = refine(G, starts, goals, D, best_plan, rd, mt);
          if (!better.empty()) {
            ++res.refine_rounds;
            const long soc = sum_of_costs(better);
            if (soc < best_soc) {
              best_soc = soc;
              best_plan = better;
              ++res.refine_improvements;
            }
            // the search may build on it too (not after the time is up: that costs O(T N log N))
            if (deadline.clock.now() < refine_deadline - reserve) apply(better);
          }
          const double t2 = deadline.clock.now();
          refine_time += t2 - t;
          slice_start = t2;
        } else {
          slice_start = t;
        }
      }
      HNode *H = open.front();
      if (H_goal && rand01(mt) < opt.random_insert_open) H = open[mt() % open.size()];
      if (H_goal && H->f >= H_goal->f) {
        if (H == open.front()) open.pop_front();
        continue;
      }
      if (!H_goal && H->C == goal_cfg) {
        H_goal = H;
        res.first_solution_s = elapsed();
        res.first_loss = H->g;
        best_plan = backtrack(H);
        best_soc = res.first_soc = sum_of_costs(best_plan);
        goal_g_seen = H->g;
        slice_start = deadline.clock.now();
        refine_deadline = std::min(deadline.at, slice_start + refine_s);
        if (!opt.star || refine_s <= 0) { res.stop = "first solution"; break; }
        continue;
      }
      const LNode *L = next_constraint(H);
      if (!L) {
        if (H == open.front()) open.pop_front();
        else open.erase(std::find(open.begin(), open.end(), H));
        continue;
      }
      Config Q;
      if (!successor(H, *L, Q)) continue;
      auto it = explored.find(Q);
      if (it != explored.end()) {
        rewrite(H, it->second);
        open.push_front(rand01(mt) >= opt.random_insert_init ? it->second : H_init);
      } else {
        open.push_front(make_node(Q, H, H->g + edge_cost(H->C, Q)));
      }
    }
    if (open.empty()) {
      res.exhausted = true;
      res.stop = H_goal ? "optimal" : "exhausted";
    }
    res.configurations = (long)explored.size();
    if (H_goal) {
      take_search_plan();
      res.solved = true;
      res.configs = best_plan;
    }
    return res;
  }
};

}  // namespace

Result lacam(const Graph &g, const std::vector<int> &starts, const std::vector<int> &goals,
             const Deadline &deadline, double refine_s, unsigned seed, const Options &opt) {
  Result res;
  double t_end;
  {
    Planner planner(g, starts, goals, deadline, refine_s, seed, opt);
    res = planner.run();
    t_end = deadline.clock.now();
  }
  res.teardown_s = deadline.clock.now() - t_end;
  return res;
}

// ---------------------------------------------------------------------------------------------
// Lifelong one-step PIBT: the rules of omnifleet_core.planning.lifelong.LifelongPlanner (the Python
// reference; its docstring gives the why of each), with the tables and the agents' priorities kept here.
struct Lifelong::Impl {
  Graph g;
  std::mt19937 mt;
  std::unordered_map<int, std::vector<int32_t>> tables;  // goal cell -> BFS distances to it
  std::vector<int> queue;
  std::vector<int> last_goal;  // per agent: its goal at the previous step (-1 idle, -2 none yet)
  std::vector<long> age;       // steps since it got that goal
  std::vector<float> tie;      // fixed with the goal
  std::vector<int> targets;
  std::vector<float> prio;
  std::vector<int> order;
  DistTable D;
  std::unique_ptr<PIBT> pibt;
  float span;

  Impl(const uint8_t *free_cells, int w, int h, unsigned seed)
      : g(free_cells, w, h), mt(seed), D(w * h), span((float)(w + h) * 4.0f) {}

  const int32_t *table(int goal) {
    auto it = tables.find(goal);
    if (it == tables.end()) {
      it = tables.emplace(goal, std::vector<int32_t>(g.cells)).first;
      bfs(g, goal, it->second.data(), queue);
    }
    return it->second.data();
  }

  bool step(const std::vector<int> &q_from, const std::vector<int> &goals, std::vector<int> &q_to) {
    const int n = (int)q_from.size();
    if ((int)last_goal.size() != n) {
      last_goal.assign(n, -2);
      age.assign(n, 0);
      tie.assign(n, 0.f);
      targets.assign(n, -1);
      prio.assign(n, 0.f);
      D.rows.assign(n, nullptr);
      pibt = std::make_unique<PIBT>(g, D, targets, nullptr, false, (unsigned)mt());
    }
    for (int i = 0; i < n; ++i) {
      const int goal = goals[i];
      const int32_t *t = table(goal >= 0 ? goal : q_from[i]);
      D.rows[i] = t;
      if (goal != last_goal[i]) {
        last_goal[i] = goal;
        age[i] = 0;
        tie[i] = std::min(0.99f, (float)t[q_from[i]] / span) + 0.0099f * rand01(mt);
      } else {
        ++age[i];
      }
      targets[i] = goal >= 0 ? goal : q_from[i];
      prio[i] = goal >= 0 ? (float)age[i] + tie[i] : -1.0f + tie[i] / 10.0f;
    }
    order.resize(n);
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return prio[a] > prio[b]; });
    q_to.assign(n, -1);
    if (pibt->step(q_from, q_to, order)) return true;
    q_to = q_from;  // PIBT could not complete the step: every agent waits
    return false;
  }
};

Lifelong::Lifelong(const uint8_t *free_cells, int width, int height, unsigned seed)
    : impl(new Impl(free_cells, width, height, seed)) {}
Lifelong::~Lifelong() = default;
const Graph &Lifelong::graph() const { return impl->g; }
size_t Lifelong::tables() const { return impl->tables.size(); }
void Lifelong::prefetch(const std::vector<int> &goals) {
  for (int v : goals) impl->table(v);
}
bool Lifelong::step(const std::vector<int> &q_from, const std::vector<int> &goals, std::vector<int> &q_to) {
  return impl->step(q_from, goals, q_to);
}

}  // namespace ofn
