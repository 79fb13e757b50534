name: db_wos
label: DB-WOS
stiffness: false
