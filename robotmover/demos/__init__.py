"""Human-object demonstrations: data model, synthetic generator, OMOMO loader, chains, storage."""
