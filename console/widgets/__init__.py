"""One widget per piece of information the operator reads (docs/console.md)."""
