//! Subcommand implementations that are tools rather than process roles.
