// The network side of the lab server, after Boost.Beast's example/advanced/server and the
// CppCon 2018 chat server: a listener accepts TCP connections, an http_session reads requests
// (body limit, timeouts) and answers them with App::handle, and a WebSocket upgrade of
// /api/sessions/{id}/stream becomes a websocket_session that the session manager feeds through
// a bounded write queue (frames dropped, and counted, for a slow viewer).
#pragma once

#include "maglev/server/api.h"
#include "maglev/server/options.h"
#include "maglev/server/session_manager.h"
#include "maglev/server/store.h"

#include <functional>
#include <memory>
#include <string>

namespace maglev::server {

// Everything a running server owns: store, metrics, sessions, app, and the Asio threads.
class LabServer {
 public:
  // Opens the store (migrations), marks runs left running by a crash as aborted, creates the
  // demo accounts on an empty database, binds the listener. Throws StoreError or
  // std::runtime_error (address in use ...) with a clear message. `log` receives the lines to
  // print (the demo passwords among them).
  LabServer(const ServerOptions& options, const std::function<void(const std::string&)>& log);
  ~LabServer();
  LabServer(const LabServer&) = delete;
  LabServer& operator=(const LabServer&) = delete;

  unsigned short port() const;   // the bound port (useful with --port 0)
  // Runs until stop() (or SIGINT/SIGTERM when handle_signals). Blocks.
  void run(bool handle_signals);
  void stop();
  App& app();
  Store& store();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace maglev::server
