openapi: 3.1.0
info:
  title: d4gr server API
  version: 1.0.0
  summary: Goal recognition with clarification dialogue for people who need help finishing everyday tasks.
  description: |
    The REST and WebSocket surface of `d4gr-server` (server/src/rest_api.cpp,
    server/src/websocket_session.cpp; the shapes are serialised by
    api/include/d4gr/api/messages.hpp). JSON everywhere; versioned under `/v1`.

    **Authentication.** Every request except `/healthz`, `/readyz`, `/metrics` and
    the static web client carries `Authorization: Bearer <token>`. Tokens are
    `d4gr_` + 43 base64url characters and are scoped:
    `admin` (everything: every session, domains, tokens), `device` (acts for exactly
    one user: creates, drives, reads and ends that user's sessions), `caregiver`
    (reads the sessions of its assigned users and watches their streams; never writes).
    A session outside a token's users is answered exactly like an unknown one
    (404 `session_not_found`), so ids do not leak.

    **Errors.** Every refusal is `application/problem+json` (RFC 9457) with a stable
    `code` (see `ProblemCode`), and, when one member is at fault, its JSON pointer in
    `field` (query parameters are named `?after`). A refused request changes nothing.

    **Methods.** Every `GET` also answers `HEAD` (same status and headers, no body) and
    every path answers `OPTIONS` (204 with `Allow`; with `--cors-origin` also the CORS
    preflight headers). A request the server cannot parse as HTTP/1.1, or whose target
    is not a clean origin-form path, is 400 `malformed_request`; over the connection
    bound, 503 `too_many_connections`; a store that cannot write, 503
    `storage_unavailable` with `Retry-After`.

    **The stream.** Every input and output of a session is appended to its dialogue
    log with a sequence number (`seq`, from 1) before it is acknowledged. The history
    endpoint pages through that log; the WebSocket (`/v1/sessions/{id}/ws`) streams it
    live, and `?after=SEQ` first replays what a reconnecting client missed. See
    `x-websocket` below and the `Ws*` schemas.

    **One event shape.** A logged event looks the same wherever the server emits it —
    a history item, a WebSocket stream frame, an entry of a step reply's `events` —
    the `Event` schema: `{seq, time, kind, id?, data}`. `seq` is always the event's own
    seq; the session's last seq is always called `last_seq` (step replies, GET /belief,
    GET /next-instruction, WebSocket `pong` and `error`). docs/server.md lists what
    changed from the earlier shapes.
  license:
    name: see the repository
servers:
  - url: http://127.0.0.1:8080
    description: the quick start (`tools/run.sh`)

security:
  - bearer: []

tags:
  - name: health
  - name: domains
  - name: sessions
  - name: stream
  - name: tokens
  - name: web

x-websocket:
  path: /v1/sessions/{id}/ws
  authentication: |
    Browsers cannot set an Authorization header on a WebSocket. The token may be
    sent as a `Sec-WebSocket-Protocol` entry `bearer.<token>` or as the
    `access_token` query parameter (never logged). A client that also offers the
    subprotocol `d4gr.v1` gets `d4gr.v1` selected in the handshake response;
    otherwise the server selects the `bearer.<token>` entry (a browser fails a
    handshake whose response selects none of its offers).
  query:
    after: resume after this seq; the frames logged after it are sent first, then live ones. Without it, only live frames.
  client_to_server:
    sensor: {$ref: '#/components/schemas/WsSensor'}
    speech: {$ref: '#/components/schemas/WsSpeech'}
    ping: {$ref: '#/components/schemas/WsPing'}
  server_to_client:
    # A frame with `kind` is a logged event (the Event schema, exactly a history
    # item); a frame with `type` is a control message to this connection only.
    event: {$ref: '#/components/schemas/Event'}
    error: {$ref: '#/components/schemas/WsError'}
    pong: {$ref: '#/components/schemas/WsPong'}
  ordering: |
    One step's events come in log order: the input (kind sensor | speech | end),
    then a `question` or an `instruction` if the policy decided one, then the
    `belief` summary. Every watcher of a session sees the same ordered stream.
    A successful input gets no separate reply: its input event arrives with the
    stream (carrying the client's `id`). A refused input gets an `error` frame
    with the client's `id`.
  read_only: A caregiver token's connection only watches; a sensor or speech frame on it is answered with an `error` frame, code `forbidden`.
  close_codes:
    1000: the session ended (after the `end` event)
    1001: idle timeout (no message or pong for --ws-idle-timeout seconds) or server shutdown
    1003: a binary frame
    1008: slow reader (the per-connection queue bound was exceeded)
    1009: message too big (--ws-max-message-bytes)
    1011: internal error
  keepalive: The server pings at a quarter of the idle timeout; an application-level `ping` message is answered with `pong`.

paths:
  /healthz:
    get:
      tags: [health]
      summary: Liveness
      security: []
      responses:
        '200':
          description: The process is up.
          content:
            application/json:
              schema:
                type: object
                required: [status]
                properties:
                  status: {const: ok}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}

  /readyz:
    get:
      tags: [health]
      summary: Readiness (sessions restored, accepting work)
      security: []
      responses:
        '200':
          description: Ready.
          content:
            application/json:
              schema:
                type: object
                required: [status, phase, replica, sessions_open, store, domains]
                properties:
                  status: {const: ready}
                  phase: {type: string, enum: [serving], description: the lifecycle phase (starting, restoring, serving, draining, stopped)}
                  replica:
                    type: object
                    required: [id, may_write]
                    properties:
                      id: {type: string, description: this replica's --replica-id}
                      may_write: {type: boolean, description: its ownership lease is fresh}
                  sessions_open: {type: integer, minimum: 0}
                  domains: {type: integer, minimum: 0}
                  store:
                    type: object
                    properties:
                      schema_version: {type: integer}
                      journal_mode: {type: string}
                      synchronous: {type: [string, integer]}
                      foreign_keys: {type: [boolean, integer]}
                      writable: {type: boolean, description: the store can make inputs durable}
        '503':
          description: Starting or restoring sessions (`not_ready`), shutting down (`shutting_down`), or the store cannot write or this replica cannot renew its ownership lease (`storage_unavailable`, with the reason and `Retry-After`).
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}

  /metrics:
    get:
      tags: [health]
      summary: Prometheus metrics
      security: []
      responses:
        '200':
          description: Prometheus text exposition format 0.0.4.
          content:
            text/plain:
              schema: {type: string}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}

  /v1/domains:
    get:
      tags: [domains]
      summary: The loaded task domains
      responses:
        '200':
          description: One summary per domain.
          content:
            application/json:
              schema:
                type: object
                required: [domains]
                properties:
                  domains:
                    type: array
                    items: {$ref: '#/components/schemas/DomainSummary'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}
        '503': {$ref: '#/components/responses/Unavailable'}

  /v1/domains/{name}:
    parameters:
      - {name: name, in: path, required: true, schema: {type: string, pattern: '^[a-z0-9][a-z0-9_-]{0,63}$'}}
    get:
      tags: [domains]
      summary: One domain document (goals, methods, steps, sensors, texts)
      responses:
        '200':
          description: The `d4gr-domain` version 1 document (docs/domain-format.md).
          content:
            application/json:
              schema: {$ref: '#/components/schemas/DomainDocument'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}
        '503': {$ref: '#/components/responses/Unavailable'}
    put:
      tags: [domains]
      summary: Load or replace a domain (admin)
      description: The document is validated fully before it is accepted; every problem is reported in `errors` with its JSON pointer.
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/DomainDocument'}
      responses:
        '200':
          description: Replaced.
          headers:
            Location: {schema: {type: string}}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/DomainPut'}
        '201':
          description: Created.
          headers:
            Location: {schema: {type: string}}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/DomainPut'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}
        '413': {$ref: '#/components/responses/TooLarge'}
        '422': {$ref: '#/components/responses/Unprocessable'}
        '503': {$ref: '#/components/responses/Unavailable'}

  /v1/sessions:
    get:
      tags: [sessions]
      summary: Sessions the token may see
      description: An admin sees every session; a device or caregiver token sees its users' sessions. A `user_id` the token may not see gives an empty list, not an error.
      parameters:
        - {name: user_id, in: query, schema: {type: string}}
        - {name: status, in: query, schema: {type: string, enum: [open, ended]}}
        - {name: limit, in: query, schema: {type: integer, minimum: 1, maximum: 1000, default: 100}}
        - {name: offset, in: query, schema: {type: integer, minimum: 0, default: 0}}
      responses:
        '200':
          description: Ordered by creation time, oldest first.
          content:
            application/json:
              schema:
                type: object
                required: [sessions, limit, offset]
                properties:
                  sessions:
                    type: array
                    items: {$ref: '#/components/schemas/Session'}
                  limit: {type: integer}
                  offset: {type: integer}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}
        '503': {$ref: '#/components/responses/Unavailable'}
    post:
      tags: [sessions]
      summary: Start a session
      description: A device token creates sessions for its own user (`user_id` may be omitted); an admin token must name the user. A caregiver token is read-only (403).
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/CreateSession'}
      responses:
        '201':
          description: Created.
          headers:
            Location: {schema: {type: string, example: /v1/sessions/ses_0123abcd}}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Session'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}
        '409': {$ref: '#/components/responses/Conflict'}
        '413': {$ref: '#/components/responses/TooLarge'}
        '422': {$ref: '#/components/responses/Unprocessable'}
        '503': {$ref: '#/components/responses/Unavailable'}

  /v1/sessions/{id}:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    get:
      tags: [sessions]
      summary: One session
      responses:
        '200':
          description: The session record.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Session'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}
        '503': {$ref: '#/components/responses/Unavailable'}
    delete:
      tags: [sessions]
      summary: End a session (its history is kept)
      responses:
        '200':
          description: Ended; the record with `status` = ended. An `end` item is appended to the log and watchers are closed with 1000.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Session'}
        '307': {$ref: '#/components/responses/OwnerRedirect'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404': {$ref: '#/components/responses/NotFound'}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}
        '409': {$ref: '#/components/responses/Conflict'}
        '503': {$ref: '#/components/responses/Unavailable'}

  /v1/sessions/{id}/events:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    post:
      tags: [sessions]
      summary: One sensor event (one time step)
      description: The readings a detected action changed (a delta over named sensors) or a full snapshot; sensors not mentioned keep their last value. Runs the belief update, then the policy's decision. A sensor event closes an open question unanswered.
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/SensorEvent'}
      responses:
        '200':
          description: The decision of this step. The new belief is at /belief and in the stream.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/EventReply'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '307': {$ref: '#/components/responses/OwnerRedirect'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404': {$ref: '#/components/responses/NotFound'}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}
        '409': {$ref: '#/components/responses/Conflict'}
        '413': {$ref: '#/components/responses/TooLarge'}
        '422': {$ref: '#/components/responses/Unprocessable'}
        '429': {$ref: '#/components/responses/RateLimited'}
        '503': {$ref: '#/components/responses/Unavailable'}

  /v1/sessions/{id}/speech:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    post:
      tags: [sessions]
      summary: What the person said (after speech-to-text)
      description: Classified yes / no / unclear; it answers the latest open question. "no" leads to the next instruction; "unclear" changes no belief and may re-ask; speech with no open question is recorded and ignored (`applied` false).
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/Speech'}
      responses:
        '200':
          description: The classification and the decision.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/SpeechReply'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '307': {$ref: '#/components/responses/OwnerRedirect'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404': {$ref: '#/components/responses/NotFound'}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}
        '409': {$ref: '#/components/responses/Conflict'}
        '413': {$ref: '#/components/responses/TooLarge'}
        '422': {$ref: '#/components/responses/Unprocessable'}
        '429': {$ref: '#/components/responses/RateLimited'}
        '503': {$ref: '#/components/responses/Unavailable'}

  /v1/sessions/{id}/belief:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    get:
      tags: [sessions]
      summary: The current belief
      description: Goal distribution (most likely first), the current step's candidates, the next steps, world-state marginals, the explanation count and the goal entropy, as of the last acknowledged step.
      responses:
        '200':
          description: The belief.
          content:
            application/json:
              schema:
                allOf:
                  - $ref: '#/components/schemas/Belief'
                  - type: object
                    required: [session_id, last_seq, world]
                    properties:
                      session_id: {type: string}
                      last_seq: {type: integer, minimum: 0, description: the session's last seq (the step this belief is of)}
        '307': {$ref: '#/components/responses/OwnerRedirect'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}
        '409': {$ref: '#/components/responses/Conflict'}
        '503': {$ref: '#/components/responses/Unavailable'}

  /v1/sessions/{id}/next-instruction:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    get:
      tags: [sessions]
      summary: The most likely next step(s) toward the most likely goal
      responses:
        '200':
          description: With human-readable texts and probabilities.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/NextInstruction'}
        '307': {$ref: '#/components/responses/OwnerRedirect'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}
        '409': {$ref: '#/components/responses/Conflict'}
        '503': {$ref: '#/components/responses/Unavailable'}

  /v1/sessions/{id}/history:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    get:
      tags: [sessions]
      summary: The dialogue history, paged
      parameters:
        - {name: after, in: query, schema: {type: integer, minimum: 0, default: 0}, description: items with seq greater than this}
        - {name: limit, in: query, schema: {type: integer, minimum: 1, maximum: 1000, default: 100}}
      responses:
        '200':
          description: One page; follow `next_after` while `has_more`. Readable after the session ended.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/HistoryPage'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}
        '503': {$ref: '#/components/responses/Unavailable'}

  /v1/sessions/{id}/ws:
    parameters:
      - $ref: '#/components/parameters/SessionId'
      - {name: after, in: query, schema: {type: integer, minimum: 0}, description: replay the frames logged after this seq first}
      - {name: access_token, in: query, schema: {type: string}, description: 'the bearer token, for clients that cannot set headers (never logged)'}
    get:
      tags: [stream]
      summary: The session's WebSocket (see x-websocket)
      security:
        - bearer: []
        - websocketProtocol: []
        - accessToken: []
      responses:
        '101':
          description: Switching protocols; the stream begins. Messages are the `Ws*` schemas.
        '400': {$ref: '#/components/responses/BadRequest'}
        '307': {$ref: '#/components/responses/OwnerRedirect'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}
        '409': {$ref: '#/components/responses/Conflict'}
        '426':
          description: A plain GET without `Upgrade` (code `invalid_parameter`, header `Upgrade` = websocket).
          headers:
            Upgrade: {schema: {const: websocket}}
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
        '503': {$ref: '#/components/responses/Unavailable'}

  /v1/tokens:
    get:
      tags: [tokens]
      summary: Every token (admin); secrets are never returned
      responses:
        '200':
          description: The tokens.
          content:
            application/json:
              schema:
                type: object
                required: [tokens]
                properties:
                  tokens:
                    type: array
                    items: {$ref: '#/components/schemas/Token'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}
        '503': {$ref: '#/components/responses/Unavailable'}
    post:
      tags: [tokens]
      summary: Create a token (admin); the secret is returned once
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              additionalProperties: false
              required: [scope]
              properties:
                scope: {type: string, enum: [admin, device, caregiver]}
                user_ids:
                  type: array
                  description: device - exactly one; caregiver - any number; admin - none
                  items: {type: string, pattern: '^[A-Za-z0-9_.@:-]{1,128}$', description: the same rule as a session's user_id}
                label: {type: string, maxLength: 256}
      responses:
        '201':
          description: Created.
          content:
            application/json:
              schema:
                type: object
                required: [id, token, scope, user_ids, label]
                properties:
                  id: {type: string}
                  token: {type: string, pattern: '^d4gr_[A-Za-z0-9_-]{43}$'}
                  scope: {type: string, enum: [admin, device, caregiver]}
                  user_ids: {type: array, items: {type: string}}
                  label: {type: string}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}
        '413': {$ref: '#/components/responses/TooLarge'}
        '422': {$ref: '#/components/responses/Unprocessable'}
        '503': {$ref: '#/components/responses/Unavailable'}

  /v1/tokens/{id}:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    delete:
      tags: [tokens]
      summary: Revoke a token (admin); it stops working within --token-cache-ms
      responses:
        '200':
          description: Revoked (revoking again is fine).
          content:
            application/json:
              schema:
                type: object
                required: [id, revoked]
                properties:
                  id: {type: string}
                  revoked: {const: true}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404': {$ref: '#/components/responses/NotFound'}
        '405': {$ref: '#/components/responses/MethodNotAllowed'}
        '503': {$ref: '#/components/responses/Unavailable'}

  /:
    get:
      tags: [web]
      summary: The person's page (web/dist/index.html); other files of web/dist at their paths, e.g. /caregiver.html
      description: Served when the server runs with `--web DIR`. Any GET outside /v1 and the health routes is a file of that directory; a missing file is 404 `not_found`.
      security: []
      responses:
        '200':
          description: The page.
          content:
            text/html: {schema: {type: string}}
        '404': {$ref: '#/components/responses/NotFound'}

components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
      description: '`d4gr_` + 43 base64url characters'
    websocketProtocol:
      type: apiKey
      in: header
      name: Sec-WebSocket-Protocol
      description: an entry `bearer.<token>` (WebSocket upgrades only)
    accessToken:
      type: apiKey
      in: query
      name: access_token
      description: WebSocket upgrades only

  parameters:
    SessionId:
      name: id
      in: path
      required: true
      schema: {type: string, maxLength: 64}

  responses:
    OwnerRedirect:
      description: 'Another live replica owns this session (docs/deploy.md): the same request, there. `Location` is the owner''s `--advertise-url` plus this target; 307 keeps the method and the body. nginx in `deploy/` follows it internally.'
      headers:
        Location: {schema: {type: string}}
        X-D4GR-Owner: {schema: {type: string}, description: the owning replica's id}
      content:
        application/json:
          schema:
            type: object
            required: [session_id, owner, location]
            properties:
              session_id: {type: string}
              owner: {type: string}
              location: {type: string}
    BadRequest:
      description: 'The request cannot be read: `malformed_json`, `json_too_deep`, `invalid_parameter` (a query parameter).'
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    Unauthorized:
      description: '`unauthorized`: no token, or an unknown or revoked one. Header `WWW-Authenticate: Bearer realm="d4gr"`.'
      headers:
        WWW-Authenticate: {schema: {type: string}}
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    Forbidden:
      description: '`forbidden`: the token''s scope does not allow this (a caregiver writing, a non-admin PUT, a device token naming another user).'
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    NotFound:
      description: '`not_found` (no such route or file), `session_not_found` (unknown, or not visible to this token), `domain_not_found`.'
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    MethodNotAllowed:
      description: '`method_not_allowed`, with an `Allow` header.'
      headers:
        Allow: {schema: {type: string}}
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    Conflict:
      description: '`session_ended` (input for, or ending of, an ended session) or `too_many_sessions`.'
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    TooLarge:
      description: '`body_too_large` (--max-body-bytes; --max-domain-bytes for PUT /v1/domains).'
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    Unprocessable:
      description: 'JSON, but not what this endpoint accepts: `missing_field`, `wrong_type`, `invalid_value`, `unknown_field`, `string_too_long`, `unknown_sensor`, `unknown_sensor_value`, `unknown_domain`, `invalid_domain` (with `errors`).'
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    RateLimited:
      description: '`rate_limited`: more than --events-per-second inputs for this session, or too many waiting. Header `Retry-After`.'
      headers:
        Retry-After: {schema: {type: integer}}
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    Unavailable:
      description: '`not_ready` (restoring sessions), `shutting_down`, `storage_busy` (retry; `Retry-After`).'
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}

  schemas:
    ProblemCode:
      type: string
      enum: [malformed_json, json_too_deep, invalid_parameter, missing_field, wrong_type, invalid_value,
             unknown_field, string_too_long, unknown_sensor, unknown_sensor_value, unknown_domain,
             invalid_domain, unknown_message_type, unauthorized, forbidden, not_found, session_not_found,
             domain_not_found, method_not_allowed, session_ended, too_many_sessions, body_too_large,
             headers_too_large, rate_limited, internal, storage_busy, shutting_down, not_ready,
             malformed_request, storage_unavailable, too_many_connections, precondition_failed, session_moved]

    Problem:
      type: object
      description: RFC 9457 problem details.
      required: [type, title, status, detail, code]
      properties:
        type: {type: string, pattern: '^urn:d4gr:problem:[a-z_]+$', description: 'urn:d4gr:problem:<code>'}
        title: {type: string}
        status: {type: integer, minimum: 400, maximum: 599}
        detail: {type: string, description: one plain sentence naming what is wrong}
        code: {$ref: '#/components/schemas/ProblemCode'}
        instance: {type: string, description: the request path}
        field: {type: string, description: 'JSON pointer of the offending member ("/readings/faucet_1.state") or "?name" for a query parameter'}
        errors:
          type: array
          items:
            type: object
            required: [field, detail]
            properties:
              field: {type: string}
              detail: {type: string}
        retry_after: {type: integer}
        request_id: {type: string}

    Session:
      type: object
      required: [id, user_id, domain, policy, seed, status, created_at, last_seq, sensor_reliability, ended_at]
      properties:
        id: {type: string}
        user_id: {type: string}
        domain: {type: string}
        policy: {type: string, enum: [d4gr, htn, always_ask, greedy]}
        seed: {type: integer, minimum: 0}
        status: {type: string, enum: [open, ended]}
        created_at: {type: integer, description: ms since the Unix epoch}
        ended_at: {type: [integer, 'null']}
        last_seq: {type: integer, minimum: 0}
        sensor_reliability: {type: [number, 'null']}
        owner: {type: [string, 'null'], description: the replica that serves the open session now (null when ended or unowned)}

    CreateSession:
      type: object
      additionalProperties: false
      required: [domain]
      properties:
        user_id: {type: string, maxLength: 128, description: required with an admin token; a device token's own user otherwise}
        domain: {type: string}
        policy: {type: string, enum: [d4gr, htn, always_ask, greedy], default: d4gr}
        seed: {type: integer, minimum: 0, maximum: 9223372036854775807}
        sensor_reliability: {type: number, minimum: 0.5, maximum: 1}

    SensorEvent:
      type: object
      additionalProperties: false
      required: [readings]
      properties:
        readings:
          type: object
          description: sensor id (`object.attribute`) -> value; at least one; unknown sensors and values are 422
          minProperties: 1
          additionalProperties: {type: string}
          example: {faucet_1.state: 'on'}
        time: {type: integer, description: the client's clock, ms since the Unix epoch}

    Speech:
      type: object
      additionalProperties: false
      required: [text]
      properties:
        text: {type: string, maxLength: 1000}

    StepRef:
      type: object
      required: [step, text]
      properties:
        step: {type: string}
        text: {type: string}

    Question:
      allOf:
        - $ref: '#/components/schemas/StepRef'
      description: '"Did you just turn on the faucet?"'

    Instruction:
      type: object
      required: [step, text, probability]
      properties:
        step: {type: string}
        text: {type: string, description: '"Please use the soap."'}
        probability: {type: number}

    Decision:
      type: object
      required: [kind]
      properties:
        kind: {type: string, enum: [wait, ask, inform]}
        question: {$ref: '#/components/schemas/Question'}
        instruction: {$ref: '#/components/schemas/Instruction'}

    StepReplyBase:
      type: object
      required: [session_id, events, last_seq, belief]
      properties:
        session_id: {type: string}
        events:
          description: the events this step logged, in order (the input first; its seq is `events[0].seq`), each exactly as history and the stream show it
          type: array
          minItems: 1
          items: {$ref: '#/components/schemas/Event'}
        last_seq: {type: integer, minimum: 1, description: the session's last seq when the reply was made (the last event of this step)}
        belief:
          description: the belief after this step, with the world marginals (as GET /belief)
          $ref: '#/components/schemas/Belief'

    EventReply:
      allOf:
        - $ref: '#/components/schemas/StepReplyBase'
        - type: object
          required: [decision, step_completed, closed_unanswered]
          properties:
            decision: {$ref: '#/components/schemas/Decision'}
            step_completed: {type: boolean}
            closed_unanswered: {type: boolean, description: the event closed an open question unanswered}

    SpeechReply:
      allOf:
        - $ref: '#/components/schemas/StepReplyBase'
        - type: object
          required: [answer, applied, decision, step_completed]
          properties:
            answer: {type: string, enum: ['yes', 'no', unclear]}
            applied: {type: boolean, description: false when no question was open (the speech is logged and ignored)}
            decision: {$ref: '#/components/schemas/Decision'}
            step_completed: {type: boolean}

    Probability:
      type: object
      required: [step, text, probability]
      properties:
        step: {type: string}
        text: {type: string}
        probability: {type: number, minimum: 0, maximum: 1}

    GoalProbability:
      type: object
      required: [goal, text, probability]
      properties:
        goal: {type: string}
        text: {type: string}
        probability: {type: number, minimum: 0, maximum: 1}

    Belief:
      type: object
      required: [step, goals, entropy, current_step, next_steps, explanation_count, open_question]
      properties:
        step: {type: integer, description: the time step (sensor events so far)}
        goals:
          type: array
          description: every goal, normalised, most likely first
          items: {$ref: '#/components/schemas/GoalProbability'}
        entropy: {type: number, minimum: 0, description: Shannon entropy of the goal distribution, bits}
        current_step:
          description: the latest sensor event's posterior over the steps it may have been; null before the first event
          oneOf:
            - type: 'null'
            - type: object
              required: [candidates, other_happen, wrong_step_suspected]
              properties:
                candidates:
                  type: array
                  items: {$ref: '#/components/schemas/Probability'}
                other_happen: {type: number}
                wrong_step_suspected: {type: boolean}
        next_steps:
          type: array
          items: {$ref: '#/components/schemas/Probability'}
        finished_goals:
          type: array
          description: >-
            goals the belief holds finished (most of its mass completed them), in the order they finished;
            `step` is the time step at which the goal was first held finished (its wall time is that step's
            belief event's `time`), `finished_by` the step that finished it
          items:
            type: object
            required: [goal, text, step, finished_by, probability]
            properties:
              goal: {type: string}
              text: {type: string}
              step: {type: integer}
              finished_by: {oneOf: [{type: string}, {type: 'null'}]}
              probability: {type: number, minimum: 0, maximum: 1}
        explanation_count: {type: integer}
        wrong_step_handled: {type: boolean}
        restarted: {type: boolean}
        bad_sensors: {type: array, items: {type: string}}
        open_question:
          oneOf:
            - type: 'null'
            - $ref: '#/components/schemas/Question'
        world:
          type: object
          description: world-state marginals, sensor id -> value -> probability (GET /belief only)
          additionalProperties:
            type: object
            additionalProperties: {type: number}

    NextInstruction:
      type: object
      required: [goal, instructions, session_id, last_seq]
      properties:
        goal:
          oneOf:
            - type: 'null'
            - $ref: '#/components/schemas/GoalProbability'
        instructions:
          type: array
          items: {$ref: '#/components/schemas/Instruction'}
        session_id: {type: string}
        last_seq: {type: integer, minimum: 0, description: the session's last seq}

    Event:
      description: |
        One logged event, the same object in history pages, WebSocket stream frames
        and step replies: `{seq, time, kind, id?, data}`. `seq` is the event's own seq
        (1, 2, ... per session); `time` the server's clock (ms since the Unix epoch);
        `id` the client's id of the WebSocket input that caused it (absent otherwise);
        `data` the kind's members. Members may come in any order.
      oneOf:
        - $ref: '#/components/schemas/SensorEventLogged'
        - $ref: '#/components/schemas/SpeechEventLogged'
        - $ref: '#/components/schemas/EndEventLogged'
        - $ref: '#/components/schemas/QuestionEventLogged'
        - $ref: '#/components/schemas/InstructionEventLogged'
        - $ref: '#/components/schemas/BeliefEventLogged'

    SensorEventLogged:
      type: object
      required: [seq, time, kind, data]
      properties:
        seq: {type: integer, minimum: 1}
        time: {type: integer}
        kind: {const: sensor}
        id: {$ref: '#/components/schemas/WsClientId'}
        data: {$ref: '#/components/schemas/SensorLogged'}

    SpeechEventLogged:
      type: object
      required: [seq, time, kind, data]
      properties:
        seq: {type: integer, minimum: 1}
        time: {type: integer}
        kind: {const: speech}
        id: {$ref: '#/components/schemas/WsClientId'}
        data: {$ref: '#/components/schemas/SpeechLogged'}

    EndEventLogged:
      type: object
      required: [seq, time, kind, data]
      properties:
        seq: {type: integer, minimum: 1}
        time: {type: integer}
        kind: {const: end}
        data: {$ref: '#/components/schemas/EndLogged'}

    QuestionEventLogged:
      type: object
      required: [seq, time, kind, data]
      properties:
        seq: {type: integer, minimum: 1}
        time: {type: integer}
        kind: {const: question}
        data: {$ref: '#/components/schemas/StepRef'}

    InstructionEventLogged:
      type: object
      required: [seq, time, kind, data]
      properties:
        seq: {type: integer, minimum: 1}
        time: {type: integer}
        kind: {const: instruction}
        data: {$ref: '#/components/schemas/Instruction'}

    BeliefEventLogged:
      type: object
      required: [seq, time, kind, data]
      properties:
        seq: {type: integer, minimum: 1}
        time: {type: integer}
        kind: {const: belief}
        id: {$ref: '#/components/schemas/WsClientId'}
        data: {$ref: '#/components/schemas/BeliefLogged'}

    SensorLogged:
      type: object
      required: [readings, source]
      properties:
        readings: {type: object, additionalProperties: {type: string}}
        source: {type: string, enum: [http, ws]}
        client_time: {type: integer}

    SpeechLogged:
      type: object
      required: [text, answer, applied, source]
      properties:
        text: {type: string}
        answer: {type: string, enum: ['yes', 'no', unclear]}
        applied: {type: boolean}
        source: {type: string, enum: [http, ws]}

    BeliefLogged:
      allOf:
        - $ref: '#/components/schemas/Belief'
        - type: object
          required: [decision, step_completed, closed_unanswered]
          properties:
            decision: {$ref: '#/components/schemas/Decision'}
            step_completed: {type: boolean}
            closed_unanswered: {type: boolean}

    EndLogged:
      type: object
      required: [source]
      properties:
        source: {type: string}

    HistoryPage:
      type: object
      required: [session_id, events, has_more, next_after]
      properties:
        session_id: {type: string}
        events:
          type: array
          items: {$ref: '#/components/schemas/Event'}
        has_more: {type: boolean}
        next_after: {type: [integer, 'null'], description: the seq to pass as `after` for the next page; null on an empty page}

    DomainSummary:
      type: object
      required: [name, title, goals, steps, sensors, default_reliability]
      properties:
        name: {type: string}
        title: {type: string}
        goals:
          type: array
          items:
            type: object
            required: [name, text]
            properties:
              name: {type: string}
              text: {type: string}
        steps: {type: integer}
        sensors: {type: integer}
        default_reliability: {type: number}

    DomainDocument:
      type: object
      description: docs/domain-format.md (`d4gr-domain`, version 1)
      required: [format, version, name, objects, steps, methods]
      properties:
        format: {const: d4gr-domain}
        version: {const: 1}
        name: {type: string}
        title: {type: string}
        notes: {type: array, items: {type: string}}
        default_reliability: {type: number}
        objects: {type: array, items: {type: object}}
        steps: {type: array, items: {type: object}}
        methods: {type: array, items: {type: object}}

    DomainPut:
      type: object
      required: [name, created]
      properties:
        name: {type: string}
        created: {type: boolean}

    Token:
      type: object
      required: [id, scope, user_ids, label, created_at, revoked_at]
      properties:
        id: {type: string}
        scope: {type: string, enum: [admin, device, caregiver]}
        user_ids: {type: array, items: {type: string}}
        label: {type: string}
        created_at: {type: integer}
        revoked_at: {type: [integer, 'null']}

    # ---- WebSocket messages (x-websocket) ----

    WsClientId:
      type: [string, integer]
      description: optional; echoed as the `id` of every event this input logged, or of the error frame that refused it

    WsSensor:
      type: object
      additionalProperties: false
      required: [type, readings]
      properties:
        type: {const: sensor}
        id: {$ref: '#/components/schemas/WsClientId'}
        readings: {type: object, additionalProperties: {type: string}}
        time: {type: integer}

    WsSpeech:
      type: object
      additionalProperties: false
      required: [type, text]
      properties:
        type: {const: speech}
        id: {$ref: '#/components/schemas/WsClientId'}
        text: {type: string, maxLength: 1000}

    WsPing:
      type: object
      required: [type]
      properties:
        type: {const: ping}
        id: {$ref: '#/components/schemas/WsClientId'}

    WsError:
      type: object
      required: [type, last_seq, code, status, title, detail]
      properties:
        type: {const: error}
        last_seq: {type: integer, minimum: 0, description: the session's last seq as this connection knows it}
        code: {$ref: '#/components/schemas/ProblemCode'}
        status: {type: integer}
        title: {type: string}
        detail: {type: string}
        field: {type: string}
        errors: {type: array, items: {type: object}}
        retry_after: {type: integer}
        id: {$ref: '#/components/schemas/WsClientId'}

    WsPong:
      type: object
      required: [type, last_seq]
      properties:
        type: {const: pong}
        last_seq: {type: integer, minimum: 0, description: the seq of the last event sent to this connection (a pong follows every frame queued before it)}
        id: {$ref: '#/components/schemas/WsClientId'}
