// SPDX-License-Identifier: MIT
#include "nkd/cl/context.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <mutex>
#include <set>
#include <sstream>

#include <unistd.h>

#include "nkd/cl/kernel_sources.h"
#include "nkd/core/hash.h"

namespace nkd::cl {

const char* error_name(cl_int code) {
  switch (code) {
#define NKD_CASE(x) \
  case x:           \
    return #x;
    NKD_CASE(CL_SUCCESS)
    NKD_CASE(CL_DEVICE_NOT_FOUND)
    NKD_CASE(CL_DEVICE_NOT_AVAILABLE)
    NKD_CASE(CL_COMPILER_NOT_AVAILABLE)
    NKD_CASE(CL_MEM_OBJECT_ALLOCATION_FAILURE)
    NKD_CASE(CL_OUT_OF_RESOURCES)
    NKD_CASE(CL_OUT_OF_HOST_MEMORY)
    NKD_CASE(CL_PROFILING_INFO_NOT_AVAILABLE)
    NKD_CASE(CL_MEM_COPY_OVERLAP)
    NKD_CASE(CL_IMAGE_FORMAT_MISMATCH)
    NKD_CASE(CL_IMAGE_FORMAT_NOT_SUPPORTED)
    NKD_CASE(CL_BUILD_PROGRAM_FAILURE)
    NKD_CASE(CL_MAP_FAILURE)
    NKD_CASE(CL_MISALIGNED_SUB_BUFFER_OFFSET)
    NKD_CASE(CL_EXEC_STATUS_ERROR_FOR_EVENTS_IN_WAIT_LIST)
    NKD_CASE(CL_COMPILE_PROGRAM_FAILURE)
    NKD_CASE(CL_LINKER_NOT_AVAILABLE)
    NKD_CASE(CL_LINK_PROGRAM_FAILURE)
    NKD_CASE(CL_DEVICE_PARTITION_FAILED)
    NKD_CASE(CL_KERNEL_ARG_INFO_NOT_AVAILABLE)
    NKD_CASE(CL_INVALID_VALUE)
    NKD_CASE(CL_INVALID_DEVICE_TYPE)
    NKD_CASE(CL_INVALID_PLATFORM)
    NKD_CASE(CL_INVALID_DEVICE)
    NKD_CASE(CL_INVALID_CONTEXT)
    NKD_CASE(CL_INVALID_QUEUE_PROPERTIES)
    NKD_CASE(CL_INVALID_COMMAND_QUEUE)
    NKD_CASE(CL_INVALID_HOST_PTR)
    NKD_CASE(CL_INVALID_MEM_OBJECT)
    NKD_CASE(CL_INVALID_IMAGE_FORMAT_DESCRIPTOR)
    NKD_CASE(CL_INVALID_IMAGE_SIZE)
    NKD_CASE(CL_INVALID_SAMPLER)
    NKD_CASE(CL_INVALID_BINARY)
    NKD_CASE(CL_INVALID_BUILD_OPTIONS)
    NKD_CASE(CL_INVALID_PROGRAM)
    NKD_CASE(CL_INVALID_PROGRAM_EXECUTABLE)
    NKD_CASE(CL_INVALID_KERNEL_NAME)
    NKD_CASE(CL_INVALID_KERNEL_DEFINITION)
    NKD_CASE(CL_INVALID_KERNEL)
    NKD_CASE(CL_INVALID_ARG_INDEX)
    NKD_CASE(CL_INVALID_ARG_VALUE)
    NKD_CASE(CL_INVALID_ARG_SIZE)
    NKD_CASE(CL_INVALID_KERNEL_ARGS)
    NKD_CASE(CL_INVALID_WORK_DIMENSION)
    NKD_CASE(CL_INVALID_WORK_GROUP_SIZE)
    NKD_CASE(CL_INVALID_WORK_ITEM_SIZE)
    NKD_CASE(CL_INVALID_GLOBAL_OFFSET)
    NKD_CASE(CL_INVALID_EVENT_WAIT_LIST)
    NKD_CASE(CL_INVALID_EVENT)
    NKD_CASE(CL_INVALID_OPERATION)
    NKD_CASE(CL_INVALID_GL_OBJECT)
    NKD_CASE(CL_INVALID_BUFFER_SIZE)
    NKD_CASE(CL_INVALID_MIP_LEVEL)
    NKD_CASE(CL_INVALID_GLOBAL_WORK_SIZE)
    NKD_CASE(CL_INVALID_PROPERTY)
    NKD_CASE(CL_INVALID_IMAGE_DESCRIPTOR)
    NKD_CASE(CL_INVALID_COMPILER_OPTIONS)
    NKD_CASE(CL_INVALID_LINKER_OPTIONS)
    NKD_CASE(CL_INVALID_DEVICE_PARTITION_COUNT)
#undef NKD_CASE
    case -1001:
      return "CL_PLATFORM_NOT_FOUND_KHR";
    default:
      return "CL_UNKNOWN_ERROR";
  }
}

ClError::ClError(const std::string& call, cl_int code, const char* file, int line)
    : Error(std::string(file) + ":" + std::to_string(line) + ": " + call + " failed: " + error_name(code) + " (" +
            std::to_string(code) + ")"),
      code_(code) {}

ClBuildError::ClBuildError(const std::string& file, const std::string& options, const std::string& log)
    : Error("OpenCL build of " + file + " failed (options '" + options + "'):\n" + log), log_(log) {}

namespace {

std::string device_string(cl_device_id d, cl_device_info what) {
  size_t n = 0;
  NKD_CL_CHECK(clGetDeviceInfo(d, what, 0, nullptr, &n));
  std::string s(n, '\0');
  NKD_CL_CHECK(clGetDeviceInfo(d, what, n, s.data(), nullptr));
  while (!s.empty() && s.back() == '\0') s.pop_back();
  return s;
}

std::string platform_string(cl_platform_id p) {
  size_t n = 0;
  NKD_CL_CHECK(clGetPlatformInfo(p, CL_PLATFORM_NAME, 0, nullptr, &n));
  std::string s(n, '\0');
  NKD_CL_CHECK(clGetPlatformInfo(p, CL_PLATFORM_NAME, n, s.data(), nullptr));
  while (!s.empty() && s.back() == '\0') s.pop_back();
  return s;
}

struct Found {
  std::string id;
  cl_device_id device;
  DeviceInfo info;
};

DeviceInfo device_info(cl_device_id dev) {
  DeviceInfo info;
  cl_platform_id platform = nullptr;
  NKD_CL_CHECK(clGetDeviceInfo(dev, CL_DEVICE_PLATFORM, sizeof platform, &platform, nullptr));
  info.platform = platform_string(platform);
  info.name = device_string(dev, CL_DEVICE_NAME);
  info.version = device_string(dev, CL_DEVICE_VERSION);
  info.driver = device_string(dev, CL_DRIVER_VERSION);
  info.c_version = device_string(dev, CL_DEVICE_OPENCL_C_VERSION);
  info.fp64 = device_string(dev, CL_DEVICE_EXTENSIONS).find("cl_khr_fp64") != std::string::npos;
  NKD_CL_CHECK(clGetDeviceInfo(dev, CL_DEVICE_MAX_WORK_GROUP_SIZE, sizeof(size_t), &info.max_work_group, nullptr));
  cl_device_type type = 0;
  NKD_CL_CHECK(clGetDeviceInfo(dev, CL_DEVICE_TYPE, sizeof type, &type, nullptr));
  info.cpu = (type & CL_DEVICE_TYPE_CPU) != 0;
  return info;
}

std::vector<Found> all_devices() {
  cl_uint np = 0;
  cl_int st = clGetPlatformIDs(0, nullptr, &np);
  if (st == -1001 || np == 0) return {};
  NKD_CL_CHECK(st);
  std::vector<cl_platform_id> ps(np);
  NKD_CL_CHECK(clGetPlatformIDs(np, ps.data(), nullptr));
  std::vector<Found> out;
  for (cl_uint p = 0; p < np; ++p) {
    cl_uint nd = 0;
    if (clGetDeviceIDs(ps[p], CL_DEVICE_TYPE_ALL, 0, nullptr, &nd) != CL_SUCCESS || nd == 0) continue;
    std::vector<cl_device_id> ds(nd);
    NKD_CL_CHECK(clGetDeviceIDs(ps[p], CL_DEVICE_TYPE_ALL, nd, ds.data(), nullptr));
    for (cl_uint d = 0; d < nd; ++d) {
      Found f;
      f.id = std::to_string(p) + ":" + std::to_string(d);
      f.device = ds[d];
      f.info = device_info(ds[d]);
      out.push_back(f);
    }
  }
  return out;
}

std::string lower(std::string s) {
  for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

}  // namespace

std::vector<std::pair<std::string, DeviceInfo>> list_devices() {
  std::vector<std::pair<std::string, DeviceInfo>> out;
  for (const Found& f : all_devices()) out.emplace_back(f.id, f.info);
  return out;
}

Buffer::Buffer(cl_context ctx, size_t bytes) : bytes_(bytes) {
  cl_int st = CL_SUCCESS;
  mem_ = clCreateBuffer(ctx, CL_MEM_READ_WRITE, std::max<size_t>(bytes, 4), nullptr, &st);
  NKD_CL_CHECK(st);
}

Buffer& Buffer::operator=(Buffer&& o) noexcept {
  if (this != &o) {
    if (mem_) clReleaseMemObject(mem_);
    mem_ = o.mem_;
    bytes_ = o.bytes_;
    o.mem_ = nullptr;
    o.bytes_ = 0;
  }
  return *this;
}

Buffer::~Buffer() {
  if (mem_ && clReleaseMemObject(mem_) != CL_SUCCESS) std::fprintf(stderr, "nkd: warning: clReleaseMemObject failed\n");
}

Context::Context(const std::string& selector_in) {
  std::string selector = selector_in;
  if (selector.empty())
    if (const char* e = std::getenv("NKD_CL_DEVICE")) selector = e;
  std::vector<Found> devs = all_devices();
  if (devs.empty())
    throw InvalidArgument("OpenCL: no platform or device found (install pocl-opencl-icd, check /etc/OpenCL/vendors)");
  const Found* pick = nullptr;
  if (selector.empty()) {
    for (const Found& f : devs)
      if (f.info.cpu && !pick) pick = &f;
    if (!pick) pick = &devs[0];
  } else {
    for (const Found& f : devs)
      if (!pick &&
          (f.id == selector || lower(f.info.platform + " " + f.info.name).find(lower(selector)) != std::string::npos))
        pick = &f;
  }
  if (!pick) {
    std::string names;
    for (const Found& f : devs) names += " " + f.id + " '" + f.info.platform + " " + f.info.name + "';";
    throw InvalidArgument("OpenCL: no device matches '" + selector + "' (found:" + names + ")");
  }
  device_ = pick->device;
  info_ = pick->info;
  cl_int st = CL_SUCCESS;
  ctx_ = clCreateContext(nullptr, 1, &device_, nullptr, nullptr, &st);
  NKD_CL_CHECK(st);
  queue_ = clCreateCommandQueue(ctx_, device_, 0, &st);
  NKD_CL_CHECK(st);
  if (const char* p = std::getenv("NKD_CL_PROFILE")) profiling_ = std::string(p) == "1";
}

Context::Context(cl_context context, cl_command_queue queue) {
  if (!context || !queue)
    throw InvalidArgument("OpenCL: a shared context needs both a cl_context and a cl_command_queue");
  cl_context owner = nullptr;
  NKD_CL_CHECK(clGetCommandQueueInfo(queue, CL_QUEUE_CONTEXT, sizeof owner, &owner, nullptr));
  if (owner != context) throw InvalidArgument("OpenCL: the shared queue belongs to another context");
  NKD_CL_CHECK(clGetCommandQueueInfo(queue, CL_QUEUE_DEVICE, sizeof device_, &device_, nullptr));
  info_ = device_info(device_);
  NKD_CL_CHECK(clRetainContext(context));
  ctx_ = context;
  NKD_CL_CHECK(clRetainCommandQueue(queue));
  queue_ = queue;
  if (const char* p = std::getenv("NKD_CL_PROFILE")) profiling_ = std::string(p) == "1";
}

Context::~Context() {
  for (auto& [k, v] : kernels_) clReleaseKernel(v);
  for (auto& [k, v] : programs_) clReleaseProgram(v);
  if (queue_) clReleaseCommandQueue(queue_);
  if (ctx_) clReleaseContext(ctx_);
}

Context& Context::shared() {
  static std::unique_ptr<Context> c;
  static std::mutex mu;
  std::lock_guard<std::mutex> lock(mu);
  if (!c) c = std::make_unique<Context>();
  return *c;
}

std::string program_source(const std::string& file) {
  auto raw = [&](const std::string& f) -> std::string {
    if (const char* dir = std::getenv("NKD_KERNEL_DIR")) {
      std::ifstream in(std::string(dir) + "/" + f);
      if (!in) throw InputError(std::string(dir) + "/" + f, "cannot open kernel source");
      std::stringstream ss;
      ss << in.rdbuf();
      return ss.str();
    }
    for (const KernelSource& k : embedded_kernel_sources())
      if (k.name == f) return k.source;
    throw InvalidArgument("OpenCL: no kernel file '" + f + "'");
  };
  // #include "name" lines are replaced by the file, recursively (nkd_common.clh includes
  // nkd_constants.h); a file already included is skipped (the headers have guards as well), and
  // a chain deeper than 8 is an error rather than a loop.
  std::set<std::string> seen;
  std::function<std::string(const std::string&, int)> expand = [&](const std::string& f, int depth) {
    if (depth > 8) throw InvalidArgument("OpenCL: kernel includes nested deeper than 8 at '" + f + "'");
    std::string out;
    std::istringstream lines(raw(f));
    for (std::string line; std::getline(lines, line);) {
      size_t at = line.find("#include \"");
      if (at == std::string::npos) {
        out += line + "\n";
        continue;
      }
      size_t e = line.find('"', at + 10);
      std::string inc = line.substr(at + 10, e - at - 10);
      if (seen.insert(inc).second) out += expand(inc, depth + 1);
    }
    return out;
  };
  seen.insert(file);
  return expand(file, 0);
}

namespace {

// hash_bytes (core/hash.h) with two seeds gives the 128-bit cache key, one the checksum of a
// cached binary.
// File: "NKDCLBI1", u64 size, the device binary, u64 checksum.

constexpr char kCacheMagic[8] = {'N', 'K', 'D', 'C', 'L', 'B', 'I', '1'};

}  // namespace

std::string program_cache_dir() {
  if (const char* d = std::getenv("NKD_CL_CACHE_DIR")) return std::string(d) == "off" ? std::string() : std::string(d);
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x) return std::string(x) + "/nkd/cl";
  if (const char* h = std::getenv("HOME"); h && *h) return std::string(h) + "/.cache/nkd/cl";
  return {};
}

std::string Context::cache_path(const std::string& source, const std::string& opts) const {
  const std::string dir = program_cache_dir();
  if (dir.empty()) return {};
  // The key: device, driver, the full source (headers inlined) and the build options.
  const std::string key =
      info_.platform + "\n" + info_.name + "\n" + info_.version + "\n" + info_.driver + "\n" + opts + "\n" + source;
  char name[40];
  std::snprintf(name, sizeof name, "%016llx%016llx",
                static_cast<unsigned long long>(hash_bytes(key.data(), key.size(), 0xcbf29ce484222325ull)),
                static_cast<unsigned long long>(hash_bytes(key.data(), key.size(), 0x84222325cbf29ce4ull)));
  return dir + "/" + name + ".clbin";
}

cl_program Context::program_from_cache(const std::string& path, const std::string& opts) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return nullptr;
  char magic[8];
  uint64_t n = 0;
  if (!in.read(magic, 8) || std::memcmp(magic, kCacheMagic, 8) != 0 || !in.read(reinterpret_cast<char*>(&n), 8) ||
      n == 0 || n > (uint64_t(1) << 31))
    return nullptr;
  std::vector<unsigned char> bin(n);
  uint64_t sum = 0;
  if (!in.read(reinterpret_cast<char*>(bin.data()), std::streamsize(n)) || !in.read(reinterpret_cast<char*>(&sum), 8) ||
      in.peek() != EOF)
    return nullptr;
  // A damaged binary never reaches the driver (whose loader need not survive one).
  if (sum != hash_bytes(bin.data(), bin.size(), 0xcbf29ce484222325ull)) return nullptr;
  const unsigned char* bp = bin.data();
  size_t len = bin.size();
  cl_int status = CL_SUCCESS, st = CL_SUCCESS;
  cl_program prog = clCreateProgramWithBinary(ctx_, 1, &device_, &len, &bp, &status, &st);
  if (st != CL_SUCCESS || status != CL_SUCCESS) {
    if (prog) clReleaseProgram(prog);
    return nullptr;
  }
  if (clBuildProgram(prog, 1, &device_, opts.c_str(), nullptr, nullptr) != CL_SUCCESS) {
    clReleaseProgram(prog);
    return nullptr;  // a stale or damaged binary: rebuilt from source and rewritten
  }
  return prog;
}

void Context::program_to_cache(cl_program prog, const std::string& path) const {
  size_t n = 0;
  if (clGetProgramInfo(prog, CL_PROGRAM_BINARY_SIZES, sizeof n, &n, nullptr) != CL_SUCCESS || n == 0) return;
  std::vector<unsigned char> bin(n);
  unsigned char* bp = bin.data();
  if (clGetProgramInfo(prog, CL_PROGRAM_BINARIES, sizeof bp, &bp, nullptr) != CL_SUCCESS) return;
  // Written to a temporary file and renamed, so a reader never sees half a binary; a cache that
  // cannot be written only costs the next process a compile.
  std::error_code ec;
  std::filesystem::create_directories(std::filesystem::path(path).parent_path(), ec);
  const std::string tmp = path + ".tmp" + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    const uint64_t len = n;
    out.write(kCacheMagic, 8);
    out.write(reinterpret_cast<const char*>(&len), 8);
    out.write(reinterpret_cast<const char*>(bin.data()), std::streamsize(n));
    const uint64_t sum = hash_bytes(bin.data(), bin.size(), 0xcbf29ce484222325ull);
    out.write(reinterpret_cast<const char*>(&sum), 8);
    if (!out) {
      std::filesystem::remove(tmp, ec);
      return;
    }
  }
  std::filesystem::rename(tmp, path, ec);
  if (ec) std::filesystem::remove(tmp, ec);
}

cl_program Context::program(const std::string& file, const std::string& options) {
  std::string key = file + "|" + options;
  if (auto it = programs_.find(key); it != programs_.end()) return it->second;
  std::string src = program_source(file);
  std::string opts = "-cl-std=CL1.2 " + options;
  const std::string cached = cache_path(src, opts);
  if (!cached.empty())
    if (cl_program prog = program_from_cache(cached, opts)) {
      ++cache_hits_;
      return programs_[key] = prog;
    }
  const char* p = src.c_str();
  size_t len = src.size();
  cl_int st = CL_SUCCESS;
  cl_program prog = clCreateProgramWithSource(ctx_, 1, &p, &len, &st);
  NKD_CL_CHECK(st);
  st = clBuildProgram(prog, 1, &device_, opts.c_str(), nullptr, nullptr);
  if (st != CL_SUCCESS) {
    size_t n = 0;
    clGetProgramBuildInfo(prog, device_, CL_PROGRAM_BUILD_LOG, 0, nullptr, &n);
    std::string log(n, '\0');
    clGetProgramBuildInfo(prog, device_, CL_PROGRAM_BUILD_LOG, n, log.data(), nullptr);
    clReleaseProgram(prog);
    throw ClBuildError(file, opts, log);
  }
  ++cache_misses_;
  if (!cached.empty()) program_to_cache(prog, cached);
  programs_[key] = prog;
  return prog;
}

cl_kernel Context::kernel(const std::string& file, const std::string& name, const std::string& options) {
  std::string key = file + "|" + options + "|" + name;
  if (auto it = kernels_.find(key); it != kernels_.end()) return it->second;
  cl_int st = CL_SUCCESS;
  cl_kernel k = clCreateKernel(program(file, options), name.c_str(), &st);
  if (st != CL_SUCCESS) throw ClError("clCreateKernel(" + file + ": " + name + ")", st, __FILE__, __LINE__);
  kernels_[key] = k;
  return k;
}

void Context::write(const Buffer& b, const void* data, size_t bytes, size_t offset, bool async) {
  if (bytes == 0) return;
  if (offset + bytes > b.bytes()) throw InvalidArgument("OpenCL write past the end of a buffer");
  NKD_CL_CHECK(
      clEnqueueWriteBuffer(queue_, b.get(), async ? CL_FALSE : CL_TRUE, offset, bytes, data, 0, nullptr, nullptr));
}

void Context::read(const Buffer& b, void* data, size_t bytes, size_t offset, bool async) {
  if (bytes == 0) return;
  if (offset + bytes > b.bytes()) throw InvalidArgument("OpenCL read past the end of a buffer");
  NKD_CL_CHECK(
      clEnqueueReadBuffer(queue_, b.get(), async ? CL_FALSE : CL_TRUE, offset, bytes, data, 0, nullptr, nullptr));
}

void Context::fill_zero(const Buffer& b) {
  cl_uchar zero = 0;
  NKD_CL_CHECK(clEnqueueFillBuffer(queue_, b.get(), &zero, 1, 0, std::max<size_t>(b.bytes(), 4), 0, nullptr, nullptr));
}

void Context::copy(const Buffer& src, const Buffer& dst, size_t bytes) {
  if (bytes == 0) return;
  if (bytes > src.bytes() || bytes > dst.bytes()) throw InvalidArgument("OpenCL copy past the end of a buffer");
  NKD_CL_CHECK(clEnqueueCopyBuffer(queue_, src.get(), dst.get(), 0, 0, bytes, 0, nullptr, nullptr));
}

void Context::run(cl_kernel k, size_t global, size_t local) {
  if (global == 0) return;
  const size_t* lp = local ? &local : nullptr;
  if (!profiling_) {
    NKD_CL_CHECK(clEnqueueNDRangeKernel(queue_, k, 1, nullptr, &global, lp, 0, nullptr, nullptr));
    return;
  }
  NKD_CL_CHECK(clFinish(queue_));
  auto t0 = std::chrono::steady_clock::now();
  NKD_CL_CHECK(clEnqueueNDRangeKernel(queue_, k, 1, nullptr, &global, lp, 0, nullptr, nullptr));
  NKD_CL_CHECK(clFinish(queue_));
  char name[256] = {0};
  clGetKernelInfo(k, CL_KERNEL_FUNCTION_NAME, sizeof name - 1, name, nullptr);
  profile_ms_[name] += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

void Context::print_profile() const {
  for (const auto& [k, ms] : profile_ms_) std::fprintf(stderr, "  %-28s %10.1f ms\n", k.c_str(), ms);
}

void Context::finish() { NKD_CL_CHECK(clFinish(queue_)); }

}  // namespace nkd::cl
