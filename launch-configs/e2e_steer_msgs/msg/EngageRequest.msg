# An engage (or disengage) request with a credential. With the node's
# `io.engage_auth: token` (the default), only a request whose `token`
# equals the node's token (`io.engage_token_file`) engages; a plain
# std_msgs/Bool true on the engage topic does not. A disengage is accepted
# from anyone. The token is sent in the clear: it guards against stray
# publishers and replayed recordings, not against someone who can read the
# DDS traffic (docs/reliability.md, threat model).

bool engage
# the node's token (one line of io.engage_token_file)
string token
# who asks (free text for the log, e.g. the operator console's name)
string source
