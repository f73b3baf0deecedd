// Stored runs (docs/storage.md): list with filters, one run with its document and changes,
// delete, the trace exports (CSV, JSON and MAT, streamed), and the bit-for-bit replay.
#include "lab.h"

#include "replay_check.h"
#include "trace_export.h"

namespace maglev::server {
namespace {


std::int64_t int_parameter(const std::string& key, const std::string& val, std::int64_t lo, std::int64_t hi) {
  std::int64_t x = 0;
  size_t used = 0;
  try {
    x = std::stoll(val, &used);
  } catch (...) {
    used = 0;
  }
  if (used != val.size() || val.empty() || x < lo || x > hi)
    throw HttpError{http::status::bad_request, "query " + config::excerpt(key) + " = " + echoed(val) + ": must be an integer in [" +
                                                   std::to_string(lo) + ", " + std::to_string(hi) + "]"};
  return x;
}

// The query of GET /api/runs; false when it names an owner that does not exist (no runs).
bool read_run_query(Lab& lab, const Call& call, RunQuery& q) {
  const User& u = *call.user;
  for (const auto& [k, val] : call.query) {
    if (k == "preset") q.preset = val;
    else if (k == "controller_type") q.controller_type = val;
    else if (k == "outcome") q.outcome = val;
    else if (k == "owner") {
      if (u.role == Role::student) throw HttpError{http::status::forbidden, "query owner: students see only their own runs"};
      auto owner = lab.store.find_user(val);
      if (!owner) return false;
      q.owner_id = owner->id;
    } else if (k == "sort") q.sort = val;
    else if (k == "order") {
      if (val != "asc" && val != "desc") throw HttpError{http::status::bad_request, "query order = " + echoed(val) + ": must be asc or desc"};
      q.descending = val == "desc";
    } else if (k == "limit") q.limit = int_parameter(k, val, 1, 1000);
    else if (k == "offset") q.offset = int_parameter(k, val, 0, std::int64_t{1} << 40);
    else if (k == "started_after_ms") q.started_after_ms = int_parameter(k, val, 0, std::int64_t{1} << 50);
    else if (k == "started_before_ms") q.started_before_ms = int_parameter(k, val, 0, std::int64_t{1} << 50);
    else
      throw HttpError{http::status::bad_request, "query " + config::excerpt(k) + ": unknown parameter (accepted: preset, controller_type, "
                                                          "outcome, owner, sort, order, limit, offset, started_after_ms, started_before_ms)"};
  }
  if (u.role == Role::student) q.owner_id = u.id;
  else if (u.role == Role::instructor) q.visible_to = u.id;   // its own runs and its courses' students'
  return true;
}

Answer list_runs(Lab& lab, Call& call) {
  call.need_user();
  RunQuery q;
  if (!read_run_query(lab, call, q)) return reply(call, {{"runs", json::array()}, {"total", 0}});
  RunPage page;
  try {
    page = lab.store.list_runs(q);
  } catch (const StoreError& e) {
    throw HttpError{http::status::bad_request, std::string("query sort: ") + e.what()};
  }
  json out = json::array();
  for (const auto& r : page.runs) out.push_back(run_summary_json(r));
  return reply(call, {{"runs", out}, {"total", page.total}, {"limit", q.limit}, {"offset", q.offset}});
}

// The run of {id} for its owner or for staff who may read every run (404 otherwise).
struct VisibleRun {
  std::int64_t id;
  RunDetail run;
  bool mine;
};

VisibleRun visible_run(Lab& lab, const Call& call) {
  const User& u = call.need_user();
  const auto id = parse_id(call.params.at("id"), "run");
  auto run = lab.store.get_run(id);
  const bool mine = run && run->summary.owner_id == u.id;
  if (!run || (!mine && !may_read_data_of(lab.store, u, run->summary.owner_id)))
    throw HttpError{http::status::not_found, "run not found"};
  return {id, std::move(*run), mine};
}

Answer get_run(Lab& lab, Call& call) {
  const VisibleRun v = visible_run(lab, call);
  json j = run_summary_json(v.run.summary);
  j["document"] = v.run.document;
  j["columns"] = v.run.columns;
  json changes = json::array();
  for (const auto& c : v.run.changes) changes.push_back({{"sample", c.sample}, {"at_ms", c.at_ms}, {"change", c.change}});
  j["changes"] = changes;
  return reply(call, j);
}

Answer delete_run(Lab& lab, Call& call) {
  const VisibleRun v = visible_run(lab, call);
  if (!v.mine && call.user->role != Role::admin) throw HttpError{http::status::forbidden, "only the run's owner can delete it"};
  if (v.run.summary.outcome == "running") throw HttpError{http::status::conflict, "the run's session is still live; stop it first"};
  lab.store.delete_run(v.id);
  return reply(call, {{"deleted", v.id}});
}

// The exports stream from the store a chunk at a time (trace_export.h): flat memory at any length.
Answer trace_csv(Lab& lab, Call& call) {
  const VisibleRun v = visible_run(lab, call);
  Answer a;
  a.response = make_response(call.req, http::status::ok, "", "text/csv; charset=utf-8");
  a.response.chunked(true);
  a.response.set(http::field::content_disposition, "attachment; filename=\"run-" + std::to_string(v.id) + ".csv\"");
  a.stream = csv_trace_source(lab.store, v.id, v.run.columns);
  return a;
}

// The MAT file (trace_export.h): written to a temporary file a group of columns at a time, then
// streamed; the trace's chunks are those stored when the request came (a running run too).
Answer trace_mat(Lab& lab, Call& call) {
  VisibleRun v = visible_run(lab, call);
  MatTrace t;
  t.run_id = v.id;
  t.extent = lab.store.trace_extent(v.id);
  if (t.extent.rows > kMatMaxRows)
    throw HttpError{http::status::payload_too_large, "run " + std::to_string(v.id) + " has " + std::to_string(t.extent.rows) +
                                                         " samples; a MAT version 5 file holds at most " + std::to_string(kMatMaxRows) +
                                                         " per column: download trace.csv"};
  t.columns = v.run.columns;
  t.preset = v.run.summary.preset;
  t.run = run_summary_json(v.run.summary);
  t.run.erase("metrics");
  t.document = std::move(v.run.document);
  t.metrics = v.run.summary.metrics;
  Answer a;
  a.response = make_response(call.req, http::status::ok, "", "application/x-matlab-data");
  a.response.chunked(true);
  a.response.set(http::field::content_disposition, "attachment; filename=\"run-" + std::to_string(v.id) + ".mat\"");
  a.stream = mat_trace_source(lab.store, std::move(t));
  return a;
}

Answer trace_json(Lab& lab, Call& call) {
  const VisibleRun v = visible_run(lab, call);
  Answer a;
  a.response = make_response(call.req, http::status::ok, "", "application/json");
  a.response.chunked(true);
  a.stream = json_trace_source(lab.store, v.id, v.run.columns, v.run.summary.sample_time_s);
  return a;
}

Answer replay(Lab& lab, Call& call) {
  const VisibleRun v = visible_run(lab, call);
  no_body(call);
  ComputeSlot slot(lab.replays_running, lab.options.max_concurrent_replays, "replay(s)", "max_concurrent_replays");
  return reply(call, compare_replay(lab.store, v.id, v.run));
}

}  // namespace

ComputeSlot::ComputeSlot(std::atomic<int>& running, int limit, const std::string& what, const std::string& option)
    : running_(running) {
  if (running_.fetch_add(1) >= limit) {
    running_.fetch_sub(1);
    throw HttpError{http::status::too_many_requests,
                    "the server computes " + std::to_string(limit) + " " + what + " at once (" + option + "); try again in a moment",
                    nullptr, 2};
  }
}

std::vector<Route> run_routes() {
  using v = http::verb;
  return {
      {v::get, "/api/runs", "stored runs (filter, sort, page)", list_runs},
      {v::get, "/api/runs/{id}", "a stored run with its document and changes", get_run},
      {v::delete_, "/api/runs/{id}", "delete one of your runs", delete_run},
      {v::get, "/api/runs/{id}/trace.csv", "a run's full-rate trace as CSV", trace_csv},
      {v::get, "/api/runs/{id}/trace.json", "a run's full-rate trace as JSON columns", trace_json},
      {v::get, "/api/runs/{id}/trace.mat", "a run's full-rate trace, document and metrics as a MATLAB MAT file", trace_mat},
      {v::post, "/api/runs/{id}/replay", "re-run the stored document in batch and compare bit for bit", replay},
  };
}

}  // namespace maglev::server
