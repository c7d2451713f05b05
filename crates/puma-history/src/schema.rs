//! The schema and its migrations: version `n` of the schema is the first `n` migrations applied
//! in order to an empty database; they run in the one transaction that reads and sets `user_version`.

/// The schema version this crate writes.
pub const SCHEMA_VERSION: u32 = MIGRATIONS.len() as u32;

/// The migrations, oldest first. Never edit one that has shipped: add the next.
pub(crate) const MIGRATIONS: [&str; 2] = [
    // 1: the tasks.
    "CREATE TABLE tasks (
        id INTEGER PRIMARY KEY,
        task_id INTEGER NOT NULL,
        task TEXT NOT NULL,
        started_unix_s REAL NOT NULL,
        finished_unix_s REAL NOT NULL,
        ok INTEGER NOT NULL,
        controller TEXT,
        gains TEXT,
        request TEXT NOT NULL,
        outcome TEXT NOT NULL,
        evaluation TEXT,
        plan TEXT,
        params TEXT NOT NULL,
        plant TEXT NOT NULL
    );
    CREATE INDEX tasks_by_task ON tasks (task, started_unix_s);
    CREATE INDEX tasks_by_time ON tasks (started_unix_s);",
    // 2: the coordinator: its choice beside each task it chose for, its automata by
    // requirement key.
    "ALTER TABLE tasks ADD COLUMN choice TEXT;
    CREATE TABLE automata (
        context TEXT PRIMARY KEY,
        state TEXT NOT NULL,
        updated_unix_s REAL NOT NULL
    );",
];
