// Reference side of the OctoMap compatibility test and benchmark: the real
// OctoMap (Debian liboctomap-dev 1.9.7), driven from Rust through files.
//
//   compat dump-bt MAP.bt OUT.txt          leaves of a .bt read by OctoMap
//   compat insert SCANS.bin MAXRANGE OUT.txt   insertPointCloud every scan, dump leaves,
//                                              and write the map as OUT.txt.bt (writeBinary)
//   compat bench SCANS.bin MAXRANGE REPEAT     time insertPointCloud (best of REPEAT), one line of figures
//
// SCANS.bin (little endian): u32 scans; per scan f32 origin[3], u32 n, f32 xyz[n][3].
// Leaf lines: "depth kx ky kz occupied logodds", kx..kz the lowest voxel key of the leaf.
#include <octomap/octomap.h>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <vector>

struct Scan {
  octomap::point3d origin;
  octomap::Pointcloud cloud;
};

static bool read_scans(const char* path, std::vector<Scan>& scans) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return false;
  uint32_t n = 0;
  f.read(reinterpret_cast<char*>(&n), 4);
  scans.resize(n);
  for (auto& s : scans) {
    float o[3];
    uint32_t m = 0;
    f.read(reinterpret_cast<char*>(o), 12);
    f.read(reinterpret_cast<char*>(&m), 4);
    std::vector<float> xyz(3 * static_cast<size_t>(m));
    f.read(reinterpret_cast<char*>(xyz.data()), 12 * static_cast<std::streamsize>(m));
    s.origin = octomap::point3d(o[0], o[1], o[2]);
    s.cloud.reserve(m);
    for (uint32_t i = 0; i < m; ++i) s.cloud.push_back(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
  }
  return static_cast<bool>(f);
}

static bool dump_leaves(const octomap::OcTree& tree, const char* path) {
  FILE* out = std::fopen(path, "w");
  if (!out) return false;
  for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
    const unsigned depth = it.getDepth();
    const unsigned low = 16 - depth;
    const unsigned mask = ~((1u << low) - 1u) & 0xffffu;
    const octomap::OcTreeKey k = it.getKey();
    std::fprintf(out, "%u %u %u %u %d %.9g\n", depth, k[0] & mask, k[1] & mask, k[2] & mask,
                 tree.isNodeOccupied(*it) ? 1 : 0, it->getLogOdds());
  }
  return std::fclose(out) == 0;
}

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: compat dump-bt|insert|bench ...\n");
    return 2;
  }
  const std::string mode = argv[1];
  if (mode == "dump-bt" && argc == 4) {
    octomap::OcTree tree(0.1);
    if (!tree.readBinary(argv[2])) {
      std::fprintf(stderr, "OctoMap could not read %s\n", argv[2]);
      return 1;
    }
    std::printf("res %g size %zu leaves %zu\n", tree.getResolution(), tree.size(),
                tree.getNumLeafNodes());
    return dump_leaves(tree, argv[3]) ? 0 : 1;
  }
  if ((mode == "insert" && argc == 5) || (mode == "bench" && argc == 5)) {
    std::vector<Scan> scans;
    if (!read_scans(argv[2], scans)) {
      std::fprintf(stderr, "cannot read scans %s\n", argv[2]);
      return 1;
    }
    const double maxrange = std::atof(argv[3]);
    if (mode == "insert") {
      octomap::OcTree tree(0.1);
      for (const auto& s : scans) tree.insertPointCloud(s.cloud, s.origin, maxrange);
      if (!dump_leaves(tree, argv[4])) return 1;
      // writeBinary converts to maximum likelihood and prunes: dump first.
      return tree.writeBinary(std::string(argv[4]) + ".bt") ? 0 : 1;
    }
    const int repeat = std::atoi(argv[4]);
    double best = 1e300;
    size_t points = 0, leaves = 0, memory = 0, nodes = 0, known = 0, occupied = 0;
    for (int r = 0; r < repeat; ++r) {
      octomap::OcTree tree(0.1);
      points = 0;
      const auto t0 = std::chrono::steady_clock::now();
      for (const auto& s : scans) {
        tree.insertPointCloud(s.cloud, s.origin, maxrange);
        points += s.cloud.size();
      }
      const auto t1 = std::chrono::steady_clock::now();
      const double sec = std::chrono::duration<double>(t1 - t0).count();
      if (sec < best) best = sec;
      leaves = tree.getNumLeafNodes();
      memory = tree.memoryUsage();
      nodes = tree.size();
      known = occupied = 0;
      for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
        const size_t n = size_t(1) << (3 * (16 - it.getDepth()));
        known += n;
        if (tree.isNodeOccupied(*it)) occupied += n;
      }
    }
    std::printf("seconds %.6f frames %zu points %zu leaves %zu nodes %zu memory %zu known %zu occupied %zu\n",
                best, scans.size(), points, leaves, nodes, memory, known, occupied);
    return 0;
  }
  std::fprintf(stderr, "bad arguments for mode %s\n", mode.c_str());
  return 2;
}
