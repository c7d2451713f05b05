//! The messages' type hashes, schemas and CDR payloads against independent references.

mod cdr_payloads;
mod type_hashes;
