#include "tensor/io_common.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cerrno>
#include <cmath>
#include <system_error>

namespace m23 {

// Both file formats are little-endian and HostArray keeps their bytes as they are, so element
// access below is a plain memcpy. A big-endian port would need byte swaps here.
static_assert(std::endian::native == std::endian::little, "m23 I/O assumes a little-endian host");

namespace {

template <class T>
T load(const uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof v);  // memcpy: file data has no alignment guarantee
  return v;
}

// Calls f(i, value) for each of the n elements, value having the element's own C++ type.
template <class F>
void visit(DType dtype, const uint8_t* src, int64_t n, F&& f) {
  switch (dtype) {
    case DType::F32:
      for (int64_t i = 0; i < n; ++i) f(i, load<float>(src + 4 * i));
      return;
    case DType::F64:
      for (int64_t i = 0; i < n; ++i) f(i, load<double>(src + 8 * i));
      return;
    case DType::I32:
      for (int64_t i = 0; i < n; ++i) f(i, load<int32_t>(src + 4 * i));
      return;
    case DType::I64:
      for (int64_t i = 0; i < n; ++i) f(i, load<int64_t>(src + 8 * i));
      return;
    case DType::U8:
      for (int64_t i = 0; i < n; ++i) f(i, src[i]);
      return;
    case DType::Bool:
      for (int64_t i = 0; i < n; ++i) f(i, static_cast<uint8_t>(src[i] != 0));
      return;
  }
  throw Error(fmt::format("HostArray: invalid dtype {}", static_cast<int>(dtype)));
}

std::string errno_message(int err) { return std::error_code(err, std::generic_category()).message(); }

// Closes a file descriptor on scope exit unless released.
class Fd {
 public:
  explicit Fd(int fd) : fd_(fd) {}
  ~Fd() {
    if (fd_ >= 0) ::close(fd_);
  }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  int get() const { return fd_; }
  // Closes now and reports the result (close can report a deferred write error, e.g. on NFS).
  int close() {
    const int rc = ::close(fd_);
    fd_ = -1;
    return rc;
  }

 private:
  int fd_;
};

}  // namespace

size_t dtype_size(DType dtype) {
  switch (dtype) {
    case DType::F32:
      return 4;
    case DType::F64:
      return 8;
    case DType::I32:
      return 4;
    case DType::I64:
      return 8;
    case DType::U8:
      return 1;
    case DType::Bool:
      return 1;
  }
  throw Error(fmt::format("dtype_size: invalid dtype {}", static_cast<int>(dtype)));
}

const char* dtype_name(DType dtype) {
  switch (dtype) {
    case DType::F32:
      return "float32";
    case DType::F64:
      return "float64";
    case DType::I32:
      return "int32";
    case DType::I64:
      return "int64";
    case DType::U8:
      return "uint8";
    case DType::Bool:
      return "bool";
  }
  return "invalid";
}

void HostArray::check(std::string_view context) const {
  const uint64_t want = io_detail::checked_nbytes(shape, dtype_size(dtype), context);
  M23_CHECK(bytes.size() == want, "{}: {} array of shape {} needs {} bytes, holds {}", context,
            dtype_name(dtype), shape, want, bytes.size());
}

HostArray HostArray::zeros(DType dtype, const Shape& shape) {
  HostArray a;
  a.dtype = dtype;
  a.shape = shape;
  a.bytes.assign(io_detail::checked_nbytes(shape, dtype_size(dtype), "HostArray::zeros"), 0);
  return a;
}

HostArray HostArray::from_bytes(DType dtype, const Shape& shape, std::vector<uint8_t> bytes) {
  HostArray a;
  a.dtype = dtype;
  a.shape = shape;
  a.bytes = std::move(bytes);
  a.check("HostArray::from_bytes");
  return a;
}

HostArray HostArray::from_tensor(const Tensor& t) {
  M23_CHECK(t.defined(), "HostArray::from_tensor: undefined tensor");
  // detach: the copy is data, not part of any autograd graph.
  const Tensor c = t.detach().contiguous();
  HostArray a;
  a.dtype = DType::F32;
  a.shape = c.shape();
  const auto* p = reinterpret_cast<const uint8_t*>(c.data());
  // Empty tensors may have no buffer; passing a null pointer to memcpy/assign is not allowed.
  if (c.numel() > 0) a.bytes.assign(p, p + c.numel() * 4);
  return a;
}

Tensor HostArray::to_tensor() const {
  check("HostArray::to_tensor");
  Tensor t = Tensor::empty(shape);
  if (numel() > 0) io_detail::convert_to_f32(dtype, bytes.data(), numel(), t.data());
  return t;
}

std::vector<float> HostArray::to_float() const {
  check("HostArray::to_float");
  std::vector<float> out(static_cast<size_t>(numel()));
  if (!out.empty()) io_detail::convert_to_f32(dtype, bytes.data(), numel(), out.data());
  return out;
}

std::vector<double> HostArray::to_double() const {
  check("HostArray::to_double");
  std::vector<double> out(static_cast<size_t>(numel()));
  visit(dtype, bytes.data(), numel(),
        [&](int64_t i, auto v) { out[static_cast<size_t>(i)] = static_cast<double>(v); });
  return out;
}

std::vector<int64_t> HostArray::to_int64() const {
  check("HostArray::to_int64");
  std::vector<int64_t> out(static_cast<size_t>(numel()));
  visit(dtype, bytes.data(), numel(), [&](int64_t i, auto v) {
    if constexpr (std::is_floating_point_v<decltype(v)>) {
      const double d = static_cast<double>(v);
      // The range test keeps the cast below defined: 2^63 itself does not fit in int64.
      M23_CHECK(std::trunc(d) == d && d >= -9223372036854775808.0 && d < 9223372036854775808.0,
                "HostArray::to_int64: element {} of the {} array is {}, not an int64 integer", i,
                dtype_name(dtype), d);
      out[static_cast<size_t>(i)] = static_cast<int64_t>(d);
    } else {
      out[static_cast<size_t>(i)] = static_cast<int64_t>(v);
    }
  });
  return out;
}

namespace io_detail {

int64_t checked_numel(const Shape& shape, std::string_view context) {
  int64_t n = 1;
  int64_t span = 1;  // product with zero extents counted as 1: bounds every stride
  for (int i = 0; i < shape.ndim(); ++i) {
    const int64_t d = shape[i];
    M23_CHECK(d >= 0, "{}: negative extent {} in shape {}", context, d, shape);
    M23_CHECK(!__builtin_mul_overflow(span, std::max<int64_t>(d, 1), &span),
              "{}: shape {} is too large (its element count overflows int64)", context, shape);
    n *= d;  // cannot overflow: n <= span
  }
  return n;
}

uint64_t checked_nbytes(const Shape& shape, size_t itemsize, std::string_view context) {
  const auto n = static_cast<uint64_t>(checked_numel(shape, context));
  uint64_t bytes = 0;
  M23_CHECK(!__builtin_mul_overflow(n, static_cast<uint64_t>(itemsize), &bytes),
            "{}: shape {} is too large (its byte size overflows)", context, shape);
  return bytes;
}

float half_to_float(uint16_t h) {
  const uint32_t sign = static_cast<uint32_t>(h & 0x8000u) << 16;
  const uint32_t exp = (h >> 10) & 0x1fu;
  const uint32_t mant = h & 0x3ffu;
  if (exp == 0) {  // zero or subnormal: mant * 2^-24, exact in float
    const float f = std::ldexp(static_cast<float>(mant), -24);
    return sign ? -f : f;
  }
  if (exp == 31) return std::bit_cast<float>(sign | 0x7f800000u | (mant << 13));  // inf / nan
  return std::bit_cast<float>(sign | ((exp + 112) << 23) | (mant << 13));         // rebias 15 -> 127
}

void convert_to_f32(DType dtype, const uint8_t* src, int64_t n, float* dst) {
  if (n <= 0) return;
  if (dtype == DType::F32) {
    std::memcpy(dst, src, static_cast<size_t>(n) * 4);
    return;
  }
  // double -> float rounds; beyond the float range IEEE conversion gives +-inf.
  visit(dtype, src, n, [&](int64_t i, auto v) { dst[i] = static_cast<float>(v); });
}

FileBytes::FileBytes(const std::filesystem::path& path, std::string_view op) {
  Fd fd(::open(path.c_str(), O_RDONLY | O_CLOEXEC));
  if (fd.get() < 0)
    throw Error(fmt::format("{}: {}: cannot open: {}", op, path.string(), errno_message(errno)));
  struct stat st {};
  if (::fstat(fd.get(), &st) != 0)
    throw Error(fmt::format("{}: {}: cannot stat: {}", op, path.string(), errno_message(errno)));
  // Directories open fine with O_RDONLY, and pipes have no size to map.
  M23_CHECK(S_ISREG(st.st_mode), "{}: {}: not a regular file", op, path.string());
  size_ = static_cast<size_t>(st.st_size);
  if (size_ == 0) return;  // mmap refuses length 0
  // MAP_POPULATE reads the whole file in one go instead of faulting page by page.
  void* m = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE | MAP_POPULATE, fd.get(), 0);
  if (m == MAP_FAILED)
    throw Error(
        fmt::format("{}: {}: cannot map {} bytes: {}", op, path.string(), size_, errno_message(errno)));
  map_ = m;
  data_ = static_cast<const uint8_t*>(m);
}

FileBytes::~FileBytes() {
  if (map_) ::munmap(map_, size_);
}

namespace {

const char* file_kind(mode_t m) {
  if (S_ISLNK(m)) return "a symbolic link";
  if (S_ISDIR(m)) return "a directory";
  if (S_ISFIFO(m)) return "a FIFO";
  if (S_ISCHR(m)) return "a character device";
  if (S_ISBLK(m)) return "a block device";
  if (S_ISSOCK(m)) return "a socket";
  return "not a regular file";
}

}  // namespace

void write_file_atomic(const std::filesystem::path& path, std::string_view op,
                       const std::function<void(FileSink&)>& produce) {
  // pid + counter: unique across processes and across threads of this process.
  static std::atomic<uint64_t> counter{0};
  std::filesystem::path tmp = path;
  tmp += fmt::format(".tmp.{}.{}", ::getpid(), counter.fetch_add(1));
  const std::string where = fmt::format("{}: {}", op, path.string());
  struct stat existing {};
  if (::lstat(path.c_str(), &existing) == 0 && !S_ISREG(existing.st_mode))
    throw Error(
        fmt::format("{}: exists and is {}; m23 writes regular files only, so it was left as it is "
                    "(remove it or give another path)",
                    where, file_kind(existing.st_mode)));

  Fd fd(::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666));
  if (fd.get() < 0)
    throw Error(
        fmt::format("{}: cannot create temporary file {}: {}", where, tmp.string(), errno_message(errno)));

  class Sink : public FileSink {
   public:
    Sink(int out_fd, const std::string& out_where) : fd_(out_fd), where_(out_where) {}
    void write(const void* data, size_t n) override {
      const auto* p = static_cast<const uint8_t*>(data);
      while (n > 0) {
        // Chunks of 1 GiB: Linux writes at most ~2 GiB per call anyway.
        const ssize_t w = ::write(fd_, p, std::min<size_t>(n, size_t{1} << 30));
        if (w < 0 && errno == EINTR) continue;
        if (w <= 0) {
          const int err = w < 0 ? errno : ENOSPC;
          throw Error(fmt::format("{}: write failed after {} bytes: {} (nothing was replaced)", where_,
                                  written_, errno_message(err)));
        }
        p += w;
        n -= static_cast<size_t>(w);
        written_ += static_cast<uint64_t>(w);
      }
    }

   private:
    int fd_;
    const std::string& where_;
    uint64_t written_ = 0;
  };

  try {
    Sink sink(fd.get(), where);
    produce(sink);
    // fsync before rename: otherwise a crash can leave the new name pointing at an empty file.
    if (::fsync(fd.get()) != 0)
      throw Error(fmt::format("{}: fsync failed: {} (nothing was replaced)", where, errno_message(errno)));
    if (fd.close() != 0)
      throw Error(fmt::format("{}: close failed: {} (nothing was replaced)", where, errno_message(errno)));
    if (::rename(tmp.c_str(), path.c_str()) != 0)
      throw Error(fmt::format("{}: cannot rename {} over it: {}", where, tmp.string(), errno_message(errno)));
  } catch (...) {
    if (fd.get() >= 0) fd.close();
    ::unlink(tmp.c_str());
    throw;
  }

  // Best effort: persist the rename itself. Failure here cannot un-write the file, so it is ignored.
  std::filesystem::path dir = path.parent_path();
  if (dir.empty()) dir = ".";
  Fd dfd(::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC));
  if (dfd.get() >= 0) ::fsync(dfd.get());
}

}  // namespace io_detail

void write_text_atomic(const std::filesystem::path& path, std::string_view text, std::string_view op) {
  io_detail::write_file_atomic(path, op,
                               [&](io_detail::FileSink& sink) { sink.write(text.data(), text.size()); });
}

namespace io_detail {

int remove_stale_temporaries(const std::filesystem::path& dir) {
  std::error_code ec;
  int removed = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    // <name>.tmp.<pid>.<n>
    const size_t at = name.rfind(".tmp.");
    if (at == std::string::npos || at == 0) continue;
    const std::string rest = name.substr(at + 5);
    const size_t dot = rest.find('.');
    if (dot == std::string::npos || dot == 0 || dot + 1 == rest.size()) continue;
    if (!std::all_of(rest.begin(), rest.end(), [](char c) { return c == '.' || (c >= '0' && c <= '9'); }))
      continue;
    if (std::count(rest.begin(), rest.end(), '.') != 1) continue;
    const long pid = std::strtol(rest.substr(0, dot).c_str(), nullptr, 10);
    if (pid <= 0 || pid == ::getpid()) continue;
    if (::kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH) continue;  // alive (or not ours to judge)
    std::error_code rm;
    if (e.is_regular_file(rm) && std::filesystem::remove(e.path(), rm)) ++removed;
  }
  return removed;
}

}  // namespace io_detail

std::string read_text_file_bounded(const std::filesystem::path& path, std::string_view op,
                                   uint64_t max_bytes) {
  std::error_code ec;
  M23_CHECK(!std::filesystem::is_directory(path, ec), "{}: {}: is a directory", op, path.string());
  Fd fd(::open(path.c_str(), O_RDONLY | O_CLOEXEC));
  M23_CHECK(fd.get() >= 0, "{}: {}: cannot open the file: {}", op, path.string(), errno_message(errno));
  std::string out;
  struct stat st {};
  if (::fstat(fd.get(), &st) == 0 && S_ISREG(st.st_mode)) {
    M23_CHECK(static_cast<uint64_t>(st.st_size) <= max_bytes,
              "{}: {}: larger than {} MiB ({} MiB); not a file this reader takes", op, path.string(),
              max_bytes >> 20, static_cast<uint64_t>(st.st_size) >> 20);
    out.reserve(static_cast<size_t>(st.st_size));
  }
  char buf[1 << 16];
  for (;;) {
    const ssize_t n = ::read(fd.get(), buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    M23_CHECK(n >= 0, "{}: {}: read error: {}", op, path.string(), errno_message(errno));
    if (n == 0) break;
    M23_CHECK(out.size() + static_cast<size_t>(n) <= max_bytes,
              "{}: {}: more than {} MiB (an endless stream such as /dev/zero?); stopped reading", op,
              path.string(), max_bytes >> 20);
    out.append(buf, static_cast<size_t>(n));
  }
  return out;
}

}  // namespace m23
