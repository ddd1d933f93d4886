// SPDX-License-Identifier: MIT
// OpenCL runtime layer: device choice (PoCL's CPU device by default; NKD_CL_DEVICE or an explicit
// selector picks another), programs built from kernels/*.cl (embedded, or read from
// $NKD_KERNEL_DIR) with the build log in the error, compiled programs and kernels reused, and
// every OpenCL call checked and reported by its error name.
#pragma once
#define CL_TARGET_OPENCL_VERSION 120
#include <CL/cl.h>

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "nkd/core/error.h"

namespace nkd::cl {

/// Symbolic name of an OpenCL status code ("CL_INVALID_WORK_GROUP_SIZE").
const char* error_name(cl_int code);

class ClError : public Error {
 public:
  ClError(const std::string& call, cl_int code, const char* file, int line);
  cl_int code() const { return code_; }

 private:
  cl_int code_;
};

class ClBuildError : public Error {
 public:
  ClBuildError(const std::string& file, const std::string& options, const std::string& log);
  const std::string& log() const { return log_; }

 private:
  std::string log_;
};

#define NKD_CL_CHECK(call)                                                                                 \
  do {                                                                                                     \
    cl_int nkd_cl_status_ = (call);                                                                        \
    if (nkd_cl_status_ != CL_SUCCESS) throw ::nkd::cl::ClError(#call, nkd_cl_status_, __FILE__, __LINE__); \
  } while (0)

struct DeviceInfo {
  std::string platform, name, version, c_version, driver;
  bool fp64 = false;
  bool cpu = false;  ///< CL_DEVICE_TYPE_CPU
  size_t max_work_group = 0;
};

/// Where compiled programs are kept, keyed by device, driver, source and options:
/// $NKD_CL_CACHE_DIR ("off": no cache), else $XDG_CACHE_HOME/nkd/cl, else ~/.cache/nkd/cl.
std::string program_cache_dir();

/// The text a program is built from: kernels/FILE ($NKD_KERNEL_DIR's, else the embedded copy) with
/// its `#include "x.clh"` lines replaced by the headers (for building it elsewhere, e.g. pyopencl).
std::string program_source(const std::string& file);

/// Devices as "platform index:device index" (a selector) with their names (nkd.list_devices() in
/// Python; the error of a selector that matches none lists them too).
std::vector<std::pair<std::string, DeviceInfo>> list_devices();

/// A device buffer (RAII).
class Buffer {
 public:
  Buffer() = default;
  Buffer(cl_context ctx, size_t bytes);
  Buffer(Buffer&& o) noexcept : mem_(o.mem_), bytes_(o.bytes_) { o.mem_ = nullptr, o.bytes_ = 0; }
  Buffer& operator=(Buffer&& o) noexcept;
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;
  ~Buffer();
  cl_mem get() const { return mem_; }
  size_t bytes() const { return bytes_; }

 private:
  cl_mem mem_ = nullptr;
  size_t bytes_ = 0;
};

class Context {
 public:
  /// selector: "" (NKD_CL_DEVICE, else the first CPU device, else the first device),
  /// "P:D" (indices), or a case-insensitive substring of "platform device". Throws ClError /
  /// InvalidArgument naming the selector and the devices found.
  explicit Context(const std::string& selector = "");
  /// Shares a caller's context and its queue (a pyopencl one, say): both are retained, and
  /// released with this object. Throws InvalidArgument when the queue is not of the context.
  Context(cl_context context, cl_command_queue queue);
  ~Context();
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  /// The process-wide default context (created on first use).
  static Context& shared();

  const DeviceInfo& info() const { return info_; }
  cl_context context() const { return ctx_; }
  cl_command_queue queue() const { return queue_; }

  /// Kernel `name` from program `file` built with `options` (cached per file and options).
  cl_kernel kernel(const std::string& file, const std::string& name, const std::string& options = "");
  /// Builds `file` with `options` (throws ClBuildError with the log); cached in the context, and
  /// on disk as the device's binary (program_cache_dir()), so later processes build from binary.
  cl_program program(const std::string& file, const std::string& options = "");
  /// Programs this context built from the on-disk cache, and from source.
  int cache_hits() const { return cache_hits_; }
  int cache_misses() const { return cache_misses_; }

  Buffer alloc(size_t bytes) { return Buffer(ctx_, bytes); }
  /// Blocking unless `async`: then `data` must stay valid until finish().
  void write(const Buffer& b, const void* data, size_t bytes, size_t offset = 0, bool async = false);
  void read(const Buffer& b, void* data, size_t bytes, size_t offset = 0, bool async = false);
  void fill_zero(const Buffer& b);
  /// Device-side copy of `bytes` from src to dst.
  void copy(const Buffer& src, const Buffer& dst, size_t bytes);
  /// Enqueues `k` over `global` work-items in work-groups of `local` (0: chosen by the runtime).
  void run(cl_kernel k, size_t global, size_t local = 0);
  void finish();
  /// With NKD_CL_PROFILE=1 every run() waits and its wall time is summed per kernel name.
  const std::map<std::string, double>& profile() const { return profile_ms_; }
  void print_profile() const;

 private:
  std::map<std::string, double> profile_ms_;
  bool profiling_ = false;
  std::string cache_path(const std::string& source, const std::string& opts) const;
  cl_program program_from_cache(const std::string& path, const std::string& opts);
  void program_to_cache(cl_program prog, const std::string& path) const;
  int cache_hits_ = 0, cache_misses_ = 0;
  DeviceInfo info_;
  cl_device_id device_ = nullptr;
  cl_context ctx_ = nullptr;
  cl_command_queue queue_ = nullptr;
  std::map<std::string, cl_program> programs_;
  std::map<std::string, cl_kernel> kernels_;
};

namespace detail {
/// One kernel argument: a Buffer's cl_mem or a plain value.
inline void set_arg(cl_kernel k, cl_uint i, const Buffer& b) {
  cl_mem m = b.get();
  NKD_CL_CHECK(clSetKernelArg(k, i, sizeof(cl_mem), &m));
}
template <class T>
void set_arg(cl_kernel k, cl_uint i, const T& v) {
  NKD_CL_CHECK(clSetKernelArg(k, i, sizeof(T), &v));
}
}  // namespace detail

}  // namespace nkd::cl
