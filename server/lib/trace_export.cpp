// Streamed trace exports (trace_export.h).
#include "trace_export.h"

#include "maglev/config/json_text.h"
#include "maglev/control/trace.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <optional>

namespace maglev::server {

namespace {

constexpr std::size_t kPieceBytes = 256 * 1024;

double value_at(const TraceChunk& c, std::size_t columns, std::int64_t row, std::size_t column) {
  double x;
  std::memcpy(&x, c.data.data() + (static_cast<std::size_t>(row) * columns + column) * 8, 8);
  return x;
}

// The chunks of a run in order, one in memory at a time.
class ChunkReader {
 public:
  ChunkReader(Store& store, std::int64_t run_id, std::size_t columns) : store_(store), run_id_(run_id), columns_(columns) {}
  // The current chunk, reading the next when the last is used up; nullptr at the end.
  const TraceChunk* current() {
    while (!chunk_ || row_ >= chunk_->sample_count) {
      chunk_ = store_.trace_chunk(run_id_, next_index_++);
      row_ = 0;
      if (!chunk_) return nullptr;
      if (chunk_->data.size() != static_cast<std::size_t>(chunk_->sample_count) * columns_ * 8)
        throw StoreError("trace chunk " + std::to_string(next_index_ - 1) + " of run " + std::to_string(run_id_) +
                         " has the wrong size");
    }
    return &*chunk_;
  }
  std::int64_t& row() { return row_; }
  void rewind() {
    chunk_.reset();
    next_index_ = 0;
    row_ = 0;
  }

 private:
  Store& store_;
  std::int64_t run_id_;
  std::size_t columns_;
  std::optional<TraceChunk> chunk_;
  std::int64_t next_index_ = 0;
  std::int64_t row_ = 0;
};

class CsvSource final : public BodySource {
 public:
  CsvSource(Store& store, std::int64_t run_id, std::vector<std::string> columns)
      : columns_(std::move(columns)), reader_(store, run_id, columns_.size()) {}
  bool next(std::string& out) override {
    if (done_) return false;
    const std::size_t start = out.size();
    if (!header_sent_) {
      for (std::size_t c = 0; c < columns_.size(); ++c) out += (c ? "," : "") + columns_[c];
      out += "\n";
      header_sent_ = true;
    }
    while (out.size() - start < kPieceBytes) {
      const TraceChunk* chunk = reader_.current();
      if (!chunk) {
        done_ = true;
        break;
      }
      std::int64_t& r = reader_.row();
      for (; r < chunk->sample_count && out.size() - start < kPieceBytes; ++r) {
        for (std::size_t c = 0; c < columns_.size(); ++c) {
          if (c) out += ',';
          control::append_csv_number(out, value_at(*chunk, columns_.size(), r, c));
        }
        out += '\n';
      }
    }
    return out.size() > start || !done_;
  }

 private:
  std::vector<std::string> columns_;
  ChunkReader reader_;
  bool header_sent_ = false;
  bool done_ = false;
};

// Column-major JSON out of row-major chunks: the chunks are read once per column.
class JsonSource final : public BodySource {
 public:
  JsonSource(Store& store, std::int64_t run_id, std::vector<std::string> columns, double sample_time_s)
      : store_(store), run_id_(run_id), columns_(std::move(columns)), sample_time_s_(sample_time_s),
        reader_(store, run_id, columns_.size()) {}
  bool next(std::string& out) override {
    if (done_) return false;
    const std::size_t start = out.size();
    if (column_ < 0) {
      const TraceExtent extent = store_.trace_extent(run_id_);
      nlohmann::json head = {{"run_id", run_id_}, {"sample_time_s", sample_time_s_}, {"rows", extent.rows},
                             {"columns", columns_}};
      std::string text = config::safe_dump(head);
      text.pop_back();   // the closing brace: "data" follows
      out += text + ",\"data\":{";
      column_ = 0;
      open_column(out);
    }
    char buf[32];
    while (out.size() - start < kPieceBytes) {
      const TraceChunk* chunk = reader_.current();
      if (!chunk) {
        out += "]";
        ++column_;
        if (column_ >= static_cast<long>(columns_.size())) {
          out += "}}";
          done_ = true;
          break;
        }
        out += ",";
        reader_.rewind();
        open_column(out);
        continue;
      }
      std::int64_t& r = reader_.row();
      for (; r < chunk->sample_count && out.size() - start < kPieceBytes; ++r) {
        if (!first_value_) out += ',';
        first_value_ = false;
        const double x = value_at(*chunk, columns_.size(), r, static_cast<std::size_t>(column_));
        if (!std::isfinite(x)) {
          out += "null";
          continue;
        }
        const auto res = std::to_chars(buf, buf + sizeof buf, x);
        out.append(buf, static_cast<std::size_t>(res.ptr - buf));
      }
    }
    return true;
  }

 private:
  void open_column(std::string& out) {
    out += config::safe_dump(nlohmann::json(columns_[static_cast<std::size_t>(column_)])) + ":[";
    first_value_ = true;
  }
  Store& store_;
  std::int64_t run_id_;
  std::vector<std::string> columns_;
  double sample_time_s_;
  ChunkReader reader_;
  long column_ = -1;
  bool first_value_ = true;
  bool done_ = false;
};

}  // namespace

std::unique_ptr<BodySource> csv_trace_source(Store& store, std::int64_t run_id, std::vector<std::string> columns) {
  return std::make_unique<CsvSource>(store, run_id, std::move(columns));
}

std::unique_ptr<BodySource> json_trace_source(Store& store, std::int64_t run_id, std::vector<std::string> columns,
                                              double sample_time_s) {
  return std::make_unique<JsonSource>(store, run_id, std::move(columns), sample_time_s);
}

}  // namespace maglev::server
