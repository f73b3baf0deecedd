// Proxying a session's requests to the server that holds it (internal to maglev_server; docs/
// scale-out.md). A session's real-time loop runs on one server; a request for it that reaches
// another server (nginx spreads them without stickiness) is sent on over the holder's internal
// address, with X-Maglev-Hop so that it is never sent on again, and X-Forwarded-For naming the
// client (the holder believes it when this server is among its trusted_proxies).
//   proxy_request   an HTTP request, answered with the holder's answer (blocking: a handler
//                   thread's work), or 503 naming the holder when it cannot be reached;
//   StreamProxy     a viewer's WebSocket relayed to the holder's stream. When the holder stops
//                   answering mid-stream (it died), the viewer gets the session's "stopped"
//                   event from this server once the run's end is stored (the holder's lease ran
//                   out and a server ended the run as aborted), then a normal close.
#pragma once

#include "maglev/server/api.h"
#include "maglev/server/cluster.h"

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>

#include <chrono>
#include <memory>
#include <string>

namespace maglev::server {

// `peer`: this connection's remote address (the client, or nginx), added to X-Forwarded-For.
Response proxy_request(const Request& request, const InternalAddress& to, const std::string& peer,
                       std::chrono::seconds timeout);

// Starts relaying: the upgrade request `upgrade` was read from `client` and not answered yet.
// `handlers` runs the store look-ups of a lost holder. `lease_s` bounds the wait for the run's
// end: after twice the lease and ten seconds more, the viewer is closed saying why.
void proxy_stream(boost::asio::ip::tcp::socket client, Request upgrade, const InternalAddress& to,
                  const std::string& peer, App& app, boost::asio::io_context& handlers, double lease_s);

// A stream upgrade for a session that has ended: accepted, the final event (App::ended_stream)
// sent, and closed normally.
void send_ended_stream(boost::asio::ip::tcp::socket client, Request upgrade, const std::string& event, App& app);

}  // namespace maglev::server
