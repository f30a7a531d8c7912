// schema.mjs — the subset of JSON Schema (2020-12, as OpenAPI 3.1 uses it)
// that docs/openapi.yaml is written in: $ref, allOf, oneOf, anyOf, type (one
// or a list), const, enum, required, properties, additionalProperties,
// minProperties, items, minimum, maximum, minLength, maxLength, pattern.
//
// `strict` also reports members an object schema does not name (an
// undocumented field in a reply is a documentation bug); the members named by
// every allOf branch count together.

export function makeValidator(doc) {
  const resolve = (s) => {
    let seen = 0;
    while (s && s.$ref) {
      if (++seen > 20) throw new Error('ref loop ' + s.$ref);
      const path = s.$ref.replace(/^#\//, '').split('/');
      s = path.reduce((o, k) => o?.[k.replace(/~1/g, '/').replace(/~0/g, '~')], doc);
      if (!s) throw new Error('unresolved ' + path.join('/'));
    }
    return s;
  };

  const typeOf = (v) => (v === null ? 'null' : Array.isArray(v) ? 'array' : Number.isInteger(v) ? 'integer' : typeof v);
  const typeOk = (t, v) => {
    const vt = typeOf(v);
    return t === vt || (t === 'number' && vt === 'integer');
  };

  // The member names an object schema documents (through allOf and $ref).
  const named = (schema, out = new Set()) => {
    const s = resolve(schema);
    if (!s || typeof s !== 'object') return out;
    if (s.properties) for (const k of Object.keys(s.properties)) out.add(k);
    if (s.additionalProperties && s.additionalProperties !== false) out.add('*');
    for (const b of s.allOf || []) named(b, out);
    // A oneOf inside an allOf: its branches' members are documented too (the
    // oneOf itself checks that one branch fits).
    for (const b of [...(s.oneOf || []), ...(s.anyOf || [])]) named(b, out);
    return out;
  };

  function validate(schema, value, path = '', { strict = false } = {}, errors = []) {
    const s = resolve(schema);
    if (s === true || s === undefined) return errors;
    if (s === false) { errors.push(`${path || '/'}: not allowed`); return errors; }
    if (s.allOf) {
      for (const b of s.allOf) validate(b, value, path, { strict: false }, errors);
      if (strict && typeOf(value) === 'object') {
        const names = named(s);
        if (!names.has('*')) for (const k of Object.keys(value)) if (!names.has(k)) errors.push(`${path}/${k}: not documented`);
        // Strictness inside the members, through their own schemas.
        for (const b of s.allOf) {
          const rb = resolve(b);
          for (const [k, ps] of Object.entries(rb.properties || {})) if (k in value) {
            const sub = [];
            validate(ps, value[k], `${path}/${k}`, { strict }, sub);
            for (const e of sub) if (e.endsWith('not documented')) errors.push(e);
          }
        }
      }
    }
    for (const key of ['oneOf', 'anyOf']) {
      if (!s[key]) continue;
      const results = s[key].map((b) => validate(b, value, path, { strict }, []));
      if (!results.some((r) => r.length === 0)) {
        errors.push(`${path || '/'}: matches none of ${key} (${results.map((r) => r[0]).join(' | ')})`);
      }
    }
    if (s.const !== undefined && value !== s.const) errors.push(`${path || '/'}: ${JSON.stringify(value)} is not ${JSON.stringify(s.const)}`);
    if (s.enum && !s.enum.includes(value)) errors.push(`${path || '/'}: ${JSON.stringify(value)} is not one of ${s.enum.join(', ')}`);
    if (s.type) {
      const types = Array.isArray(s.type) ? s.type : [s.type];
      if (!types.some((t) => typeOk(t, value))) {
        errors.push(`${path || '/'}: ${typeOf(value)} is not ${types.join(' or ')}`);
        return errors;
      }
    }
    const vt = typeOf(value);
    if (vt === 'object') {
      for (const r of s.required || []) if (!(r in value)) errors.push(`${path}/${r}: missing`);
      if (s.minProperties !== undefined && Object.keys(value).length < s.minProperties) errors.push(`${path || '/'}: fewer than ${s.minProperties} members`);
      const props = s.properties || {};
      for (const [k, v] of Object.entries(value)) {
        if (props[k]) validate(props[k], v, `${path}/${k}`, { strict }, errors);
        else if (s.additionalProperties === false) errors.push(`${path}/${k}: not allowed`);
        else if (s.additionalProperties && typeof s.additionalProperties === 'object') validate(s.additionalProperties, v, `${path}/${k}`, { strict }, errors);
        else if (strict && s.properties && !s.allOf) errors.push(`${path}/${k}: not documented`);
      }
    }
    if (vt === 'array' && s.items) value.forEach((v, i) => validate(s.items, v, `${path}/${i}`, { strict }, errors));
    if ((vt === 'number' || vt === 'integer')) {
      if (s.minimum !== undefined && value < s.minimum) errors.push(`${path || '/'}: ${value} < ${s.minimum}`);
      if (s.maximum !== undefined && value > s.maximum) errors.push(`${path || '/'}: ${value} > ${s.maximum}`);
    }
    if (vt === 'string') {
      if (s.minLength !== undefined && value.length < s.minLength) errors.push(`${path || '/'}: shorter than ${s.minLength}`);
      if (s.maxLength !== undefined && value.length > s.maxLength) errors.push(`${path || '/'}: longer than ${s.maxLength}`);
      if (s.pattern && !new RegExp(s.pattern).test(value)) errors.push(`${path || '/'}: does not match ${s.pattern}`);
    }
    return errors;
  }

  return { validate, resolve };
}
