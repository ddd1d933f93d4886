// SPDX-License-Identifier: MIT
// nkd._nkd: the C++ facade (nkd/nkd.h, nkd/nkd_rt.h) for Python through nanobind. Arrays come in
// as C-contiguous float32 / uint32 (the Python layer, nkd/__init__.py, checks and converts them)
// and go out as numpy arrays that own their memory. The GIL is released while nkd builds,
// queries or traces.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <cstring>
#include <filesystem>
#include <memory>
#include <vector>

#include "nkd/cl/context.h"
#include "nkd/core/error.h"
#include "nkd/core/timer.h"
#include "nkd/geometry/mesh.h"
#include "nkd/geometry/sampling.h"
#include "nkd/io/gltf.h"
#include "nkd/nkd.h"
#include "nkd/nkd_rt.h"
#include "nkd/neural/policy.h"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using Points = nb::ndarray<const float, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using Rays = nb::ndarray<const float, nb::shape<-1, 6>, nb::c_contig, nb::device::cpu>;
using Triangles = nb::ndarray<const uint32_t, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;

std::vector<nkd::Vec3> to_points(const Points& a) {
  std::vector<nkd::Vec3> v(a.shape(0));
  static_assert(sizeof(nkd::Vec3) == 3 * sizeof(float), "Vec3 is three floats");
  if (!v.empty()) std::memcpy(v.data(), a.data(), v.size() * sizeof(nkd::Vec3));
  return v;
}

// A mesh from (V, 3) float32 vertices and (T, 3) uint32 triangles (indices checked by its users).
nkd::Mesh to_mesh(const Points& vertices, const Triangles& triangles) {
  nkd::Mesh mesh;
  mesh.positions = to_points(vertices);
  mesh.triangles.resize(triangles.shape(0));
  if (!mesh.triangles.empty())
    std::memcpy(mesh.triangles.data(), triangles.data(), mesh.triangles.size() * sizeof(mesh.triangles[0]));
  return mesh;
}

// Queries: finite and within range, or an InputError naming the array, the count and the first row.
std::vector<nkd::Vec3> to_queries(const Points& a) {
  std::vector<nkd::Vec3> v = to_points(a);
  nkd::validate_points(v, "<x>");
  return v;
}

// A numpy array owning `v`'s memory, of the given shape.
template <class T>
nb::ndarray<nb::numpy, T> to_numpy(std::vector<T>&& v, std::initializer_list<size_t> shape) {
  auto* owned = new std::vector<T>(std::move(v));
  nb::capsule owner(owned, [](void* p) noexcept { delete static_cast<std::vector<T>*>(p); });
  return nb::ndarray<nb::numpy, T>(owned->data(), shape, owner);
}

// The C++ time of the last facade call this thread made through the module (the bench's measure
// of the binding's overhead: the Python call's wall time against it).
thread_local double t_last_ms = 0;
struct CallTimer {
  nkd::Timer t;
  ~CallTimer() { t_last_ms = t.ms(); }
};

nb::object json_loads(const std::string& s) { return nb::module_::import_("json").attr("loads")(s); }

nkd::Inference inference_of(const std::string& s) { return nkd::parse_inference(s); }

nkd::SplitSearch expansion_of(const std::string& s) { return nkd::parse_split_search_name(s); }

// The tree's nodes as arrays: axis (uint32, 3 = leaf), split (float32), a/b (uint32; inner: a is the
// right child's index, the left child follows its parent; leaf: the range of prim_indices).
nb::dict tree_arrays(const nkd::KdTree& t) {
  std::vector<uint32_t> axis(t.nodes.size()), a(t.nodes.size()), b(t.nodes.size());
  std::vector<float> split(t.nodes.size());
  for (size_t i = 0; i < t.nodes.size(); ++i) {
    axis[i] = t.nodes[i].axis;
    split[i] = t.nodes[i].split;
    a[i] = t.nodes[i].a;
    b[i] = t.nodes[i].b;
  }
  const size_t n = t.nodes.size();
  nb::dict d;
  d["axis"] = to_numpy(std::move(axis), {n});
  d["split"] = to_numpy(std::move(split), {n});
  d["a"] = to_numpy(std::move(a), {n});
  d["b"] = to_numpy(std::move(b), {n});
  std::vector<uint32_t> prims = t.prim_indices;
  const size_t np = prims.size();
  d["prim_indices"] = to_numpy(std::move(prims), {np});
  d["bounds"] =
      nb::make_tuple(t.bounds.lo.x, t.bounds.lo.y, t.bounds.lo.z, t.bounds.hi.x, t.bounds.hi.y, t.bounds.hi.z);
  return d;
}

}  // namespace

NB_MODULE(_nkd, m) {
  m.doc() = "nkd's C++ library (k-d trees, BVHs, the neural top-tree builder); use it through the nkd package.";

  // nkd's errors as Python's: a file that is not there -> FileNotFoundError, any other problem of
  // a file or an array -> ValueError, a bad option -> ValueError, OpenCL and the rest -> RuntimeError.
  nb::register_exception_translator([](const std::exception_ptr& p, void*) {
    try {
      std::rethrow_exception(p);
    } catch (const nkd::InputError& e) {
      std::error_code ec;
      const bool missing = !e.path().empty() && e.path()[0] != '<' && !std::filesystem::exists(e.path(), ec);
      PyErr_SetString(missing ? PyExc_FileNotFoundError : PyExc_ValueError, e.what());
    } catch (const nkd::InvalidArgument& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    } catch (const nkd::Error& e) {
      PyErr_SetString(PyExc_RuntimeError, e.what());
    }
  });

  m.def("version", &nkd::version);
  m.def("program_source", &nkd::cl::program_source, "file"_a,
        "The text kernels/FILE is built from (the embedded copy, its includes inlined).");
  m.attr("MAX_K") = nkd::kMaxK;
  m.attr("CHECK_EVERY_POINT") = nkd::kCheckEveryPoint;  // check="all"
  m.attr("MAX_COORDINATE") = double(nkd::kMaxCoordinate);

  nb::class_<nkd::Device>(m, "Device")
      .def(nb::init<const std::string&>(), "selector"_a = "")
      .def_static(
          "from_pointers",
          [](uintptr_t ctx, uintptr_t queue) {
            return new nkd::Device(reinterpret_cast<cl_context>(ctx), reinterpret_cast<cl_command_queue>(queue));
          },
          "context"_a, "queue"_a, nb::rv_policy::take_ownership)
      .def_static("shared", &nkd::Device::shared, nb::rv_policy::reference)
      .def("info",
           [](nkd::Device& d) {
             const nkd::cl::DeviceInfo& i = d.info();
             nb::dict out;
             out["platform"] = i.platform;
             out["name"] = i.name;
             out["version"] = i.version;
             out["driver"] = i.driver;
             out["cpu"] = i.cpu;
             out["fp64"] = i.fp64;
             return out;
           })
      .def(
          "program_builds",
          [](nkd::Device& d) {
            auto lock = d.lock();
            return nb::make_tuple(d.context().cache_hits(), d.context().cache_misses());
          },
          "(programs loaded from the on-disk cache, programs compiled from source) on this Device")
      .def("context_pointers", [](nkd::Device& d) {
        return nb::make_tuple(reinterpret_cast<uintptr_t>(d.context().context()),
                              reinterpret_cast<uintptr_t>(d.context().queue()));
      });

  m.def(
      "list_devices",
      [] {
        nb::list out;
        for (const auto& [id, info] : nkd::cl::list_devices()) {
          nb::dict d;
          d["selector"] = id;
          d["platform"] = info.platform;
          d["name"] = info.name;
          d["cpu"] = info.cpu;
          d["fp64"] = info.fp64;
          out.append(d);
        }
        return out;
      },
      "The OpenCL devices: their selectors (\"P:D\", for Device(selector=...)) and names.");

  m.def("load_scene", [](const std::string& path) {
    nkd::Scene s;
    {
      nb::gil_scoped_release release;
      s = nkd::load_gltf(path);
    }
    const size_t v = s.mesh.positions.size(), t = s.mesh.triangles.size();
    std::vector<float> pos(3 * v);
    std::vector<uint32_t> tri(3 * t);
    if (v) std::memcpy(pos.data(), s.mesh.positions.data(), pos.size() * sizeof(float));
    if (t) std::memcpy(tri.data(), s.mesh.triangles.data(), tri.size() * sizeof(uint32_t));
    nb::dict info;
    info["path"] = s.path;
    info["input_triangles"] = s.report.input_triangles;
    info["zero_area_dropped"] = s.report.zero_area_dropped;
    info["non_triangle_skipped"] = s.report.non_triangle_skipped;
    info["mesh_instances"] = s.mesh_instances;
    return nb::make_tuple(to_numpy(std::move(pos), {v, 3}), to_numpy(std::move(tri), {t, 3}), info);
  });

  m.def(
      "last_call_ms", [] { return t_last_ms; },
      "Milliseconds the C++ side of this thread's last build, query or trace took (the binding's overhead "
      "is the Python call's wall time minus this).");

  m.def(
      "sample_surface",
      [](const Points& vertices, const Triangles& triangles, size_t n, uint64_t seed) {
        nkd::Mesh mesh = to_mesh(vertices, triangles);
        for (size_t t = 0; t < mesh.triangles.size(); ++t)
          for (int k = 0; k < 3; ++k)
            if (mesh.triangles[t][k] >= mesh.positions.size())
              throw nkd::InputError("<triangles>", "triangle " + std::to_string(t) + " indexes a vertex out of range");
        if (mesh.triangles.empty()) throw nkd::InputError("<triangles>", "no triangles to sample");
        std::vector<nkd::Vec3> p;
        {
          nb::gil_scoped_release release;
          p = nkd::sample_surface_area_weighted(mesh, n, seed);
        }
        std::vector<float> flat(3 * p.size());
        if (!p.empty()) std::memcpy(flat.data(), p.data(), flat.size() * sizeof(float));
        return to_numpy(std::move(flat), {p.size(), 3});
      },
      "vertices"_a, "triangles"_a, "n"_a, "seed"_a = 1);

  m.def(
      "triangle_normals",
      [](const Points& vertices, const Triangles& triangles,
         nb::ndarray<const uint32_t, nb::ndim<1>, nb::c_contig> ids) {
        const size_t n = ids.shape(0), nt = triangles.shape(0), nv = vertices.shape(0);
        const float* v = vertices.data();
        const uint32_t* t = triangles.data();
        std::vector<float> out(3 * n, 0.0f);
        for (size_t i = 0; i < n; ++i) {
          const uint32_t id = ids.data()[i];
          if (id >= nt) continue;  // a miss (INVALID_ID): 0
          const uint32_t a = t[3 * id], b = t[3 * id + 1], c = t[3 * id + 2];
          if (a >= nv || b >= nv || c >= nv) continue;
          const nkd::Vec3 p0(v[3 * a], v[3 * a + 1], v[3 * a + 2]), p1(v[3 * b], v[3 * b + 1], v[3 * b + 2]),
              p2(v[3 * c], v[3 * c + 1], v[3 * c + 2]);
          const nkd::Vec3 ng = glm::cross(p1 - p0, p2 - p0);
          const float len = glm::length(ng);
          if (len > 0) out[3 * i] = ng.x / len, out[3 * i + 1] = ng.y / len, out[3 * i + 2] = ng.z / len;
        }
        return to_numpy(std::move(out), {n, 3});
      },
      "vertices"_a, "triangles"_a, "ids"_a,
      "Unit geometric normals ((v1 - v0) x (v2 - v0)) of triangles ids; 0 for a miss.");

  m.def("bundled_model_path", [](const std::string& task) { return nkd::bundled_model_path(task); });

  nb::class_<nkd::Model>(m, "Model")
      .def_static("load", &nkd::Model::load, "path"_a, "task"_a = "")
      .def_prop_ro("path", &nkd::Model::path)
      .def_prop_ro("task", [](const nkd::Model& md) { return std::string(nkd::to_string(md.task())); })
      .def_prop_ro("depth", &nkd::Model::depth)
      .def_prop_ro("metadata", [](const nkd::Model& md) { return json_loads(md.model().metadata); })
      .def_prop_ro("config", [](const nkd::Model& md) { return json_loads(nkd::neural_config_to_json(md.config())); })
      .def_prop_ro("params",
                   [](const nkd::Model& md) {
                     nb::list out;
                     for (const auto& level : md.model().params) {
                       std::vector<double> p = level;
                       const size_t n = p.size();
                       out.append(to_numpy(std::move(p), {n}));
                     }
                     return out;
                   })
      .def(
          "infer_top",
          [](const nkd::Model& md, nkd::Device& dev, const Points& samples, int depth, const std::string& inference,
             std::vector<float> box) {
            std::vector<nkd::Vec3> s = to_points(samples);
            nkd::Bounds b;
            if (box.size() == 6) b = nkd::Bounds{{box[0], box[1], box[2]}, {box[3], box[4], box[5]}};
            const nkd::Inference mode = inference_of(inference);
            nkd::KdTree t;
            {
              nb::gil_scoped_release release;
              CallTimer timer;
              t = md.infer_top(dev, s, depth, mode, b);
            }
            return tree_arrays(t);
          },
          "device"_a, "samples"_a, "depth"_a = -1, "inference"_a = "recursive", "box"_a = std::vector<float>());

  nb::class_<nkd::PointTree>(m, "PointTree")
      .def(
          "__init__",
          [](nkd::PointTree* self, const Points& points, const std::string& builder, const std::string& model,
             int depth, size_t samples, uint64_t seed, const std::string& inference, const std::string& expansion,
             uint32_t bucket, long long check, const std::string& check_pricing, int threads, nkd::Device* device) {
            nkd::TreeOptions o;
            o.builder = nkd::parse_builder(builder, nkd::kTreeBuilders);
            o.model = model;
            o.depth = depth;
            o.samples = samples;
            o.seed = seed;
            o.inference = inference_of(inference);
            o.expansion = expansion_of(expansion);
            o.bucket = bucket;
            o.check = check;
            o.check_pricing = nkd::parse_check_pricing(check_pricing);
            o.threads = threads;
            std::vector<nkd::Vec3> pts = to_points(points);
            nb::gil_scoped_release release;
            CallTimer timer;
            new (self) nkd::PointTree(pts, o, device, "<array>");
          },
          "points"_a, "builder"_a = "neural", "model"_a = "", "depth"_a = -1, "samples"_a = 2048, "seed"_a = 1,
          "inference"_a = "recursive", "expansion"_a = "fast", "bucket"_a = nkd::kDefaultBucket, "check"_a = -1,
          "check_pricing"_a = nkd::to_string(nkd::TreeOptions{}.check_pricing), "threads"_a = 0,
          "device"_a.none() = nb::none())
      .def_static(
          "load",
          [](const Points& points, const std::string& path, bool trust) {
            std::vector<nkd::Vec3> pts = to_points(points);
            nb::gil_scoped_release release;
            return new nkd::PointTree(nkd::PointTree::load(pts, path, trust, "<array>"));
          },
          "points"_a, "path"_a, "trust"_a = false, nb::rv_policy::take_ownership)
      .def("save",
           [](const nkd::PointTree& t, const std::string& path) {
             nb::gil_scoped_release release;
             t.save(path);
           })
      .def_prop_ro("size", &nkd::PointTree::size)
      .def_prop_ro("report_json", &nkd::PointTree::report_json)
      .def("tree", [](const nkd::PointTree& t) { return tree_arrays(t.tree()); })
      .def(
          "knn",
          [](const nkd::PointTree& t, const Points& qs, int k, int threads) {
            std::vector<nkd::Vec3> q = to_queries(qs);
            std::vector<uint32_t> ids;
            std::vector<float> d2;
            {
              nb::gil_scoped_release release;
              CallTimer timer;
              t.knn(q, k, ids, d2, threads);
            }
            const size_t n = q.size(), kk = size_t(k);
            return nb::make_tuple(to_numpy(std::move(d2), {n, kk}), to_numpy(std::move(ids), {n, kk}));
          },
          "queries"_a, "k"_a, "threads"_a = 0, "(dist2 float32 (Q, k), ids uint32 (Q, k)); padding +inf / 2^32-1")
      .def(
          "radius",
          [](const nkd::PointTree& t, const Points& qs, float r, int threads) {
            std::vector<nkd::Vec3> q = to_queries(qs);
            std::vector<uint64_t> offsets;
            std::vector<uint32_t> ids;
            std::vector<float> d2;
            {
              nb::gil_scoped_release release;
              CallTimer timer;
              t.radius(q, r, offsets, ids, d2, threads);
            }
            const size_t no = offsets.size(), ni = ids.size();
            return nb::make_tuple(to_numpy(std::move(offsets), {no}), to_numpy(std::move(ids), {ni}),
                                  to_numpy(std::move(d2), {ni}));
          },
          "queries"_a, "r"_a, "threads"_a = 0)
      .def(
          "radius_count",
          [](const nkd::PointTree& t, const Points& qs, float r, int threads) {
            std::vector<nkd::Vec3> q = to_queries(qs);
            std::vector<uint32_t> c;
            {
              nb::gil_scoped_release release;
              c = t.radius_count(q, r, threads);
            }
            const size_t n = c.size();
            return to_numpy(std::move(c), {n});
          },
          "queries"_a, "r"_a, "threads"_a = 0)
      .def(
          "locate",
          [](const nkd::PointTree& t, const Points& qs, int threads) {
            std::vector<nkd::Vec3> q = to_queries(qs);
            std::vector<uint32_t> c;
            {
              nb::gil_scoped_release release;
              c = t.locate(q, threads);
            }
            const size_t n = c.size();
            return to_numpy(std::move(c), {n});
          },
          "queries"_a, "threads"_a = 0);

  nb::class_<nkd::RayScene>(m, "RayScene")
      .def(
          "__init__",
          [](nkd::RayScene* self, const Points& vertices, const Triangles& triangles, const std::string& builder,
             const std::string& quality, const std::string& leaves, uint32_t max_leaf, double split_capacity, int depth,
             size_t samples, uint64_t seed, const std::string& model, const std::string& inference, int threads,
             nkd::Device* device) {
            nkd::Mesh mesh = to_mesh(vertices, triangles);
            nkd::RayOptions o;
            o.builder = nkd::parse_builder(builder, nkd::kRayBuilders);
            o.quality = nkd::parse_bvh_quality(quality);
            o.leaves = nkd::parse_ray_leaves(leaves);
            o.max_leaf = max_leaf;
            o.split_capacity = split_capacity;
            o.depth = depth;
            o.samples = samples;
            o.seed = seed;
            o.model = model;
            o.inference = inference_of(inference);
            o.threads = threads;
            nb::gil_scoped_release release;
            CallTimer timer;
            new (self) nkd::RayScene(mesh, o, device, "<arrays>");
          },
          "vertices"_a, "triangles"_a, "builder"_a = "neural", "quality"_a = "high", "leaves"_a = "bvh",
          "max_leaf"_a = 8, "split_capacity"_a = 0.2, "depth"_a = -1, "samples"_a = 2048, "seed"_a = 1, "model"_a = "",
          "inference"_a = "recursive", "threads"_a = 0, "device"_a.none() = nb::none())
      .def_prop_ro("report_json", &nkd::RayScene::report_json)
      .def_prop_ro("triangles", &nkd::RayScene::triangles)
      .def(
          "intersect",
          [](const nkd::RayScene& s, const Rays& rays, float tnear, float tfar, int threads) {
            std::vector<nkd::Ray> r = nkd::rays_from_rows(rays.data(), rays.shape(0), tnear, tfar, "<rays>");
            std::vector<nkd::Hit> hits;
            {
              nb::gil_scoped_release release;
              CallTimer timer;
              s.intersect(r, hits, threads);
            }
            const size_t n = hits.size();
            std::vector<float> t(n), uv(2 * n);
            std::vector<uint32_t> id(n);
            for (size_t i = 0; i < n; ++i)
              t[i] = hits[i].t, id[i] = hits[i].tri, uv[2 * i] = hits[i].u, uv[2 * i + 1] = hits[i].v;
            return nb::make_tuple(to_numpy(std::move(t), {n}), to_numpy(std::move(id), {n}),
                                  to_numpy(std::move(uv), {n, 2}));
          },
          "rays"_a, "tnear"_a = 0.0f, "tfar"_a = std::numeric_limits<float>::infinity(), "threads"_a = 0)
      .def(
          "occluded",
          [](const nkd::RayScene& s, const Rays& rays, float tnear, float tfar, int threads) {
            std::vector<nkd::Ray> r = nkd::rays_from_rows(rays.data(), rays.shape(0), tnear, tfar, "<rays>");
            std::vector<uint8_t> occ;
            {
              nb::gil_scoped_release release;
              s.occluded(r, occ, threads);
            }
            const size_t n = occ.size();
            return to_numpy(std::move(occ), {n});
          },
          "rays"_a, "tnear"_a = 0.0f, "tfar"_a = std::numeric_limits<float>::infinity(), "threads"_a = 0);
}
