//! The HTTP side of the gateway: the routes and their handlers, the pages
//! and their scripts, the WebSocket, the token and its checks, the limits
//! (flood, bodies, connections), the error answer and the JSON shapes.
//!
//! - `routes`, `map_routes`, `garden_routes`, `record_routes`: the router
//!   and the JSON endpoints (state and commands, saved maps, the mission's
//!   and the saved gardens, layers, record and report); `schedule_routes`:
//!   the owner's mowing windows.
//! - `live`: the WebSocket that pushes the state.
//! - `page`: the pages, with `dashboard.html`, `dashboard.js`, `maps.html`
//!   and `maps.js` beside it.
//! - `view`: the JSON shapes of the mirrored state.
//! - `auth`, `token`: the token, the login cookie, the origin and host
//!   checks.
//! - `rate_limit`, `serve`: the flood limit per client, the connection cap
//!   and header timeout of the listener.
//! - `error`: the error answer.

pub mod auth;
pub mod error;
pub mod garden_routes;
pub mod live;
pub mod map_routes;
pub mod page;
pub mod rate_limit;
pub mod record_routes;
pub mod routes;
pub mod schedule_routes;
pub mod serve;
pub mod token;
pub mod view;
