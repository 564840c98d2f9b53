//! # web
//!
//! The dashboard's askama templates and static assets.
