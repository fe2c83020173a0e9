"""Credentials, zenoh TLS/ACL configuration files and the endpoint policy (docs/security.md)."""
