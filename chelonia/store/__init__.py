"""Persistence: the SQLite ledger and what touches it (run leases, co-design studies), the home folder, folders
written whole. Imports no other room of chelonia."""
