name: db_ws
label: DB-WS
