"""The ground floor: what every other windcli package may use, and which imports none of them.

errors (one-line user errors), status (one status vocabulary), validate (the file readers'
checks), io (files in and out), plotting (the way into matplotlib), shipped (where the shipped
data files are), types (the shared array aliases) and static_lu (sparse LU with a static
elimination order, used by the power flow and the batched checks).
"""
