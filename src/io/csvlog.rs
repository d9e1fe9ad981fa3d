//! Reading CSV logs by column name, with the file and line of every problem.

use crate::error::{Error, Location, Result};
use crate::io::logformat::{detect_delimiter, Expr, LogFormat, NumberReader, Orientation};
use crate::io::{Input, TextColumn};
use crate::units::{Quantity, Units};
use std::collections::HashMap;
use std::io::Read;
use std::path::Path;

/// Which columns a command needs from a log.
#[derive(Debug, Clone, Default)]
pub struct TableSpec {
    /// Numeric columns that must be present.
    pub required: Vec<String>,
    /// Numeric columns read when present.
    pub optional: Vec<String>,
    /// Text columns read when present (`id`, `set`, `region`, `plane`...).
    pub text: Vec<String>,
    /// Keep every row's fields as written (for commands that pass columns through).
    pub keep_raw: bool,
    /// How the log is written (column map, separator, decimal mark, units); the default is
    /// plain CSV with kincal's column names. Set with [`TableSpec::with_format`].
    pub format: LogFormat,
    /// Per-column factors from the log's units to the robot file's, resolved from `format`
    /// for one robot by [`TableSpec::with_format`].
    pub scale: Option<HashMap<String, f64>>,
    /// The units values are read into (the robot file's), set with the format.
    pub units: Option<Units>,
}

impl TableSpec {
    /// A spec with these required numeric columns.
    pub fn required<S: AsRef<str>>(cols: &[S]) -> Self {
        TableSpec {
            required: cols.iter().map(|c| c.as_ref().to_string()).collect(),
            ..Default::default()
        }
    }
    /// Add optional numeric columns.
    pub fn optional<S: AsRef<str>>(mut self, cols: &[S]) -> Self {
        self.optional
            .extend(cols.iter().map(|c| c.as_ref().to_string()));
        self
    }
    /// Keep the raw rows too.
    pub fn raw(mut self) -> Self {
        self.keep_raw = true;
        self
    }
    /// Add optional text columns.
    pub fn text<S: AsRef<str>>(mut self, cols: &[S]) -> Self {
        self.text
            .extend(cols.iter().map(|c| c.as_ref().to_string()));
        self
    }
    /// Read the log in this format, converting its units to file units `units`, with joint
    /// columns `q1..qN` of these quantities (angles for revolute joints). With a robot file:
    /// `TableSpec::with_format` (in `crate::robot::logs`).
    pub fn with_format_for(
        mut self,
        format: &LogFormat,
        units: Units,
        joints: &[Quantity],
    ) -> Self {
        self.scale = Some(format.scales_for(units, joints));
        self.units = Some(units);
        self.format = format.clone();
        self
    }
    /// Read the log in this format, converting its units to `units` with `joints` revolute joint
    /// columns `q1..qN` (for a command that has no robot file).
    pub fn with_format_units(self, format: &LogFormat, units: Units, joints: usize) -> Self {
        self.with_format_for(format, units, &vec![Quantity::Angle; joints])
    }
}

/// A log read into columns. Numbers are as written (file units); conversion is the caller's.
#[derive(Debug, Clone, Default)]
pub struct Table {
    /// The name of the input, for messages.
    pub source: String,
    /// The header as written.
    pub headers: Vec<String>,
    /// Numeric columns that were asked for and present.
    pub numeric: HashMap<String, Vec<f64>>,
    /// Text columns that were asked for and present.
    pub text: HashMap<String, TextColumn>,
    /// The 1-based file line of each row.
    pub lines: Vec<u64>,
    /// Every row's fields as written, when asked for.
    pub raw: Vec<csv::StringRecord>,
    /// kincal column names that the log format's column map defines (they count as present).
    pub mapped: Vec<String>,
}

impl Table {
    /// Number of data rows.
    pub fn len(&self) -> usize {
        self.lines.len()
    }
    /// True when there are no data rows.
    pub fn is_empty(&self) -> bool {
        self.lines.is_empty()
    }
    /// A numeric column; panics if it was not asked for as required (a programming error).
    pub fn col(&self, name: &str) -> &[f64] {
        self.numeric
            .get(name)
            .map(|v| v.as_slice())
            .unwrap_or_else(|| panic!("column {name} not read"))
    }
    /// A numeric column if present.
    pub fn get(&self, name: &str) -> Option<&[f64]> {
        self.numeric.get(name).map(|v| v.as_slice())
    }
    /// A text column if present.
    pub fn text_col(&self, name: &str) -> Option<&TextColumn> {
        self.text.get(name)
    }
    /// Whether a column is in the header or defined by the log format's column map.
    pub fn has(&self, name: &str) -> bool {
        self.headers.iter().any(|h| h == name) || self.mapped.iter().any(|m| m == name)
    }
    /// Location of row `i` (and a column), for messages.
    pub fn at(&self, i: usize, column: &str) -> Location {
        Location::at(&self.source, self.lines[i], column)
    }
    /// How many columns named `q1`, `q2`, ... the header has, counting from `q1` without gaps.
    pub fn joint_columns(&self) -> usize {
        (1..).take_while(|k| self.has(&format!("q{k}"))).count()
    }
}

/// The joint column names `q1..qN`.
pub fn joint_names(n: usize) -> Vec<String> {
    (1..=n).map(|k| format!("q{k}")).collect()
}

/// Read a CSV log from a file or stdin. The header names the columns; any order is allowed and
/// unknown columns are ignored. Every required column must exist; every number must be finite.
/// The spec's [`LogFormat`] says how the log is written: columns it maps are computed from the
/// log's own columns, and numbers come back in the robot file's units.
pub fn read_table(input: &Input, spec: &TableSpec) -> Result<Table> {
    let name = input.name();
    if let Input::Path(path) = input {
        if let Some(table) = read_file_in_chunks(path, &name, spec, CHUNK_BYTES)? {
            return Ok(table);
        }
    }
    let text = decode_text(read_bytes(input)?, &name, Decoding::Lenient)?;
    parse_table(&text, &name, spec)
}

/// Bytes of a large log read (and parsed) at a time by [`read_file_in_chunks`].
const CHUNK_BYTES: usize = 8 << 20;

/// Read a large log file (at least [`PARALLEL_BYTES`]) `chunk` bytes at a time, each chunk cut
/// after its last line end and parsed (on all cores) into the columns before the next is read,
/// so that the file's bytes are never whole in memory beside the columns. The table, and the
/// first error in file order with its line, are those of [`parse_table`] on the whole text.
/// `None` when the file is small or not plain enough to be read this way (a byte-order mark,
/// NUL bytes, bytes that are not UTF-8, a CR, a quote, a `--decimal auto` log with a `;` or tab
/// separator, or no header in the first chunk): the caller reads it whole.
fn read_file_in_chunks(
    path: &Path,
    name: &str,
    spec: &TableSpec,
    chunk: usize,
) -> Result<Option<Table>> {
    let io_err = |e: std::io::Error| Error::Io {
        path: name.to_string(),
        source: e,
    };
    let mut file = open_file(path)?;
    let len = match file.metadata() {
        Ok(m) if m.is_file() => m.len() as usize,
        _ => return Ok(None),
    };
    if len < PARALLEL_BYTES {
        return Ok(None);
    }
    let mut buf: Vec<u8> = Vec::with_capacity(chunk + chunk / 8);
    let mut more = fill(&mut file, &mut buf, chunk).map_err(io_err)?;
    if buf.starts_with(b"\xEF\xBB\xBF")
        || buf.starts_with(b"\xFF\xFE")
        || buf.starts_with(b"\xFE\xFF")
        || buf.iter().take(4096).any(|b| *b == 0)
    {
        return Ok(None);
    }
    let Some(mut end) = cut_after_line(&buf, more) else {
        return Ok(None);
    };
    let Some(text) = plain_text(&buf[..end]) else {
        return Ok(None);
    };
    if !text
        .lines()
        .any(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
    {
        return Ok(None);
    }
    let (prep, rdr) = prepare(text, name, spec)?;
    let ctx = prep.context(name, spec);
    if ctx.decimal == crate::io::logformat::Decimal::Auto && ctx.delimiter != b',' {
        return Ok(None);
    }
    let Some(start) = body_start(text.as_bytes(), &rdr) else {
        return Ok(None);
    };
    let parts = crate::parallel::threads();
    let mut base = text[..start].bytes().filter(|b| *b == b'\n').count() as u64;
    let Some((mut rows, newlines)) = read_chunk(&buf[start..end], base, parts, &ctx)? else {
        return Ok(None);
    };
    base += newlines;
    // Room for the rows still to come, estimated from the first chunk's (with a margin: pages
    // reserved and never written cost no memory).
    let per_row = (end - start) / rows.lines.len().max(1);
    rows.reserve((len - end) / per_row.max(1) * 5 / 4 + 1024);
    while more {
        buf.drain(..end);
        more = fill(&mut file, &mut buf, chunk).map_err(io_err)?;
        end = match cut_after_line(&buf, more) {
            Some(e) => e,
            None => return Ok(None),
        };
        let Some((piece, newlines)) = read_chunk(&buf[..end], base, parts, &ctx)? else {
            return Ok(None);
        };
        rows.append(piece);
        base += newlines;
    }
    drop(buf);
    finish(rows, prep, name, spec).map(Some)
}

/// The rows of `body`, a chunk of a log after line `base` that starts at a line start, read in
/// at most `parts` pieces on as many threads, and its number of line ends; `None` when a piece
/// is not [`plain_text`]. Each piece checks its bytes, counts its line ends and reads its rows
/// numbered from 0 at the same time; the rows' lines are then moved by the pieces before it. A
/// piece with an error is read again with its real first line, so that the message names it.
fn read_chunk(
    body: &[u8],
    base: u64,
    parts: usize,
    ctx: &RowContext,
) -> Result<Option<(Rows, u64)>> {
    let pieces = split_byte_lines(body, parts);
    type Piece<'p> = Option<(&'p str, u64, Result<Rows>)>;
    fn read<'p>(piece: &'p [u8], ctx: &RowContext) -> Piece<'p> {
        let text = plain_text(piece)?;
        if let Some((rows, newlines)) = read_plain(text, 0, ctx) {
            return Some((text, newlines, Ok(rows)));
        }
        let newlines = piece.iter().map(|b| (*b == b'\n') as u64).sum();
        let rdr = ctx
            .reader()
            .has_headers(false)
            .flexible(true)
            .from_reader(piece);
        Some((text, newlines, read_rows(rdr, piece, 0, ctx)))
    }
    let results: Vec<Piece> = if pieces.len() == 1 {
        vec![read(pieces[0], ctx)]
    } else {
        std::thread::scope(|sc| {
            let handles: Vec<_> = pieces
                .iter()
                .map(|piece| sc.spawn(move || read(piece, ctx)))
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join().unwrap_or_else(|_| {
                        Some((
                            "",
                            0,
                            Err(Error::Failed(
                                "internal: a log-reading thread failed".into(),
                            )),
                        ))
                    })
                })
                .collect()
        })
    };
    let mut all = Rows::new(ctx);
    let mut at = base;
    for r in results {
        let Some((text, newlines, rows)) = r else {
            return Ok(None);
        };
        let mut rows = match rows {
            Ok(rows) => rows,
            Err(_) => {
                let rdr = ctx
                    .reader()
                    .has_headers(false)
                    .flexible(true)
                    .from_reader(text.as_bytes());
                return Err(read_rows(rdr, text.as_bytes(), at, ctx)
                    .err()
                    .unwrap_or_else(|| {
                        Error::Failed("internal: a log piece read twice gave two answers".into())
                    }));
            }
        };
        for l in &mut rows.lines {
            *l += at;
        }
        all.append(rows);
        at += newlines;
    }
    Ok(Some((all, at - base)))
}

/// `body` cut into at most `parts` pieces of about equal length, each ending after a line end
/// (the last at the end of `body`).
fn split_byte_lines(b: &[u8], parts: usize) -> Vec<&[u8]> {
    let mut pieces = Vec::with_capacity(parts);
    let mut from = 0;
    for k in 1..parts {
        let target = (b.len() * k / parts).max(from);
        let Some(nl) = b[target..].iter().position(|c| *c == b'\n') else {
            break;
        };
        let end = target + nl + 1;
        pieces.push(&b[from..end]);
        from = end;
    }
    pieces.push(&b[from..]);
    pieces
}

/// Append up to `want` bytes of `file` to `buf` (into its spare room, without zeroing it
/// first); false when the file ended.
fn fill(file: &mut std::fs::File, buf: &mut Vec<u8>, want: usize) -> std::io::Result<bool> {
    let got = Read::take(&mut *file, want as u64).read_to_end(buf)?;
    Ok(got == want)
}

/// Where a chunk of a log ends: after its last line end, or at its end when the file ended;
/// `None` when a line is longer than the chunk.
fn cut_after_line(buf: &[u8], more: bool) -> Option<usize> {
    if more {
        buf.iter().rposition(|b| *b == b'\n').map(|i| i + 1)
    } else {
        Some(buf.len())
    }
}

/// A chunk as text when a reader of the whole log would read it as it is: UTF-8, no CR (the
/// whole-text path rewrites CRLF) and no quote (a quoted field may hold a line end). The bytes
/// are scanned 64 at a time without stopping early, which the compiler vectorises.
fn plain_text(bytes: &[u8]) -> Option<&str> {
    if !plain_bytes(bytes) {
        return None;
    }
    std::str::from_utf8(bytes).ok()
}

/// True when `bytes` hold no CR and no quote (see [`plain_text`]), scanned 64 at a time without
/// stopping early, which the compiler vectorises.
fn plain_bytes(bytes: &[u8]) -> bool {
    !bytes.chunks(64).any(|c| {
        c.iter()
            .fold(false, |a, b| a | (*b == b'\r') | (*b == b'"'))
    })
}

/// Open an input file for reading; a directory is refused (exit status 2) instead of failing
/// at the first read.
pub fn open_file(path: &Path) -> Result<std::fs::File> {
    let name = path.display().to_string();
    if path.is_dir() {
        return Err(Error::input(
            Location::file(name),
            "is a directory: expected a file",
        ));
    }
    std::fs::File::open(path).map_err(|e| Error::Io {
        path: name,
        source: e,
    })
}

/// The bytes of a file or of standard input.
pub fn read_bytes(input: &Input) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    let read = match input {
        Input::Path(p) => open_file(p)?.read_to_end(&mut bytes),
        Input::Stdin => std::io::stdin().read_to_end(&mut bytes),
    };
    read.map_err(|e| Error::Io {
        path: input.name(),
        source: e,
    })?;
    Ok(bytes)
}

/// Read a text file (robot, plane, format or errors file) as UTF-8; see [`decode_text`].
pub fn read_text_file(path: &Path) -> Result<String> {
    let input = Input::Path(path.to_path_buf());
    decode_text(read_bytes(&input)?, &input.name(), Decoding::Strict)
}

/// How [`decode_text`] treats bytes that are not UTF-8.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decoding {
    /// Refuse them, naming the line.
    Strict,
    /// Replace them with U+FFFD (a log's unused column may hold a Windows-1252 degree sign);
    /// [`parse_table`] refuses a replaced byte in any field it uses.
    Lenient,
}

/// The replacement character a lenient decoding puts in place of a byte that is not UTF-8.
const NOT_UTF8: char = char::REPLACEMENT_CHARACTER;

/// The message for text that is not UTF-8.
const NOT_UTF8_FIX: &str = "a byte that is not UTF-8 (Windows-1252 or Latin-1 text?): save the file as UTF-8, e.g. `iconv -f WINDOWS-1252 -t UTF-8`";

/// Text from bytes: a UTF-8 byte-order mark is skipped; UTF-16 (byte-order mark FF FE or FE FF,
/// or NUL bytes) is refused with the conversion to make (exit status 2); bytes that are not
/// UTF-8 are refused with their line, or replaced (see [`Decoding`]).
pub fn decode_text(mut bytes: Vec<u8>, name: &str, how: Decoding) -> Result<String> {
    if bytes.starts_with(b"\xEF\xBB\xBF") {
        bytes.drain(..3);
    }
    let body = &bytes[..];
    let utf16 = if body.starts_with(b"\xFF\xFE") {
        Some("UTF-16 little-endian (byte-order mark FF FE)")
    } else if body.starts_with(b"\xFE\xFF") {
        Some("UTF-16 big-endian (byte-order mark FE FF)")
    } else if body.iter().take(4096).any(|b| *b == 0) {
        Some("UTF-16 or binary (it has NUL bytes)")
    } else {
        None
    };
    if let Some(what) = utf16 {
        return Err(Error::input(
            Location::line(name, 1),
            format!("the file is {what}, not UTF-8 text: save it as UTF-8, e.g. `iconv -f UTF-16 -t UTF-8`"),
        ));
    }
    match String::from_utf8(bytes) {
        Ok(t) => Ok(t),
        Err(e) => {
            let valid = e.utf8_error().valid_up_to();
            let body = e.into_bytes();
            let body = &body[..];
            let line = 1 + body[..valid].iter().filter(|b| **b == b'\n').count();
            match how {
                Decoding::Strict => Err(Error::input(
                    Location::line(name, line as u64),
                    NOT_UTF8_FIX,
                )),
                Decoding::Lenient => Ok(String::from_utf8_lossy(body).into_owned()),
            }
        }
    }
}

/// A reader that turns CRLF line ends into LF (the csv reader counts a CRLF file's lines one
/// short, so every line number in a message would be off); a lone CR is kept.
pub struct LfLines<R> {
    inner: R,
    raw: Vec<u8>,
    buf: Vec<u8>,
    pos: usize,
    held_cr: bool,
    eof: bool,
}

impl<R: Read> LfLines<R> {
    /// Wrap `inner`.
    pub fn new(inner: R) -> Self {
        LfLines {
            inner,
            raw: vec![0; 1 << 16],
            buf: Vec::new(),
            pos: 0,
            held_cr: false,
            eof: false,
        }
    }

    fn refill(&mut self) -> std::io::Result<()> {
        let n = self.inner.read(&mut self.raw)?;
        self.buf.clear();
        self.pos = 0;
        if n == 0 {
            self.eof = true;
            if std::mem::take(&mut self.held_cr) {
                self.buf.push(b'\r');
            }
            return Ok(());
        }
        // A CR at the end of one read waits for the next to see whether an LF follows.
        let mut prev_cr = std::mem::take(&mut self.held_cr);
        for &b in &self.raw[..n] {
            if prev_cr && b != b'\n' {
                self.buf.push(b'\r');
            }
            prev_cr = b == b'\r';
            if !prev_cr {
                self.buf.push(b);
            }
        }
        self.held_cr = prev_cr;
        Ok(())
    }
}

impl<R: Read> Read for LfLines<R> {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        while self.pos == self.buf.len() {
            if self.eof || out.is_empty() {
                return Ok(0);
            }
            self.refill()?;
        }
        let n = out.len().min(self.buf.len() - self.pos);
        out[..n].copy_from_slice(&self.buf[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}

/// Refuse a header that names a column the command reads twice (the first copy would win
/// silently): exit status 2 naming both columns, the file and the header line.
pub(crate) fn check_unique_headers(
    headers: &[String],
    read: impl Fn(&str) -> bool,
    name: &str,
    line: u64,
) -> Result<()> {
    for (j, h) in headers.iter().enumerate() {
        if h.is_empty() || !read(h) {
            continue;
        }
        if let Some(i) = headers[..j].iter().position(|g| g == h) {
            return Err(Error::input(
                Location::line(name, line),
                format!(
                    "columns {} and {} are both named '{h}': rename or remove one so that it is clear which is read",
                    i + 1,
                    j + 1
                ),
            ));
        }
    }
    Ok(())
}

/// Parse CSV text (see [`read_table`]); `name` names it in messages.
pub fn parse_table(text: &str, name: &str, spec: &TableSpec) -> Result<Table> {
    // The csv reader counts a CRLF file's lines one short: read it with LF line ends.
    let unix;
    let text = if text.contains('\r') {
        unix = text.replace("\r\n", "\n");
        unix.as_str()
    } else {
        text
    };
    if let Some(table) = parse_plain(text, name, spec) {
        return table;
    }
    let (prep, rdr) = prepare(text, name, spec)?;
    let ctx = prep.context(name, spec);
    let rows = match parallel_body(text, &rdr, &ctx) {
        Some((start, parts)) => {
            let base = text[..start].bytes().filter(|b| *b == b'\n').count() as u64;
            read_pieces(&text[start..], base, parts, &ctx)?
        }
        None => {
            let plain = body_start(text.as_bytes(), &rdr)
                .filter(|_| plain_bytes(text.as_bytes()))
                .and_then(|start| {
                    let base = text[..start].bytes().filter(|b| *b == b'\n').count() as u64;
                    read_plain(&text[start..], base, &ctx)
                });
            match plain {
                Some((rows, _)) => rows,
                None => read_rows(rdr, text.as_bytes(), 0, &ctx)?,
            }
        }
    };
    finish(rows, prep, name, spec)
}

/// What [`parse_table`] learns from a log's header: the columns and how each wanted one is
/// computed.
struct Prepared {
    headers: Vec<String>,
    numeric_idx: Vec<(String, Terms)>,
    text_idx: Vec<(String, usize)>,
    scales: Vec<f64>,
    delimiter: u8,
}

impl Prepared {
    /// What reading the rows needs.
    fn context<'a>(&'a self, name: &'a str, spec: &TableSpec) -> RowContext<'a> {
        RowContext {
            name,
            headers: &self.headers,
            numeric: &self.numeric_idx,
            scales: &self.scales,
            text: &self.text_idx,
            keep_raw: spec.keep_raw,
            decimal: spec.format.decimal,
            delimiter: self.delimiter,
        }
    }
}

/// Read and check the header of `text` (LF line ends; it need only hold the log's first lines
/// up to the header's line end), resolving the spec's columns: the checks [`parse_table`]
/// documents, and a reader of `text` positioned after the header.
fn prepare<'t>(
    text: &'t str,
    name: &str,
    spec: &TableSpec,
) -> Result<(Prepared, csv::Reader<&'t [u8]>)> {
    let (scale, delimiter) = settings(text, name, spec)?;
    // Flexible: a row with the wrong number of fields is refused by `read_rows`, which knows
    // its line (the csv reader does not count comment lines).
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .delimiter(delimiter)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    // The header is the first line that is neither blank nor a comment.
    let header_line = text
        .lines()
        .position(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .map_or(1, |i| i as u64 + 1);
    let headers: Vec<String> = rdr
        .headers()
        .map_err(|e| csv_error(&e, name))?
        .iter()
        .map(|h| h.trim_start_matches('\u{feff}').to_string())
        .collect();
    let prep = resolve(headers, header_line, scale, delimiter, name, spec)?;
    Ok((prep, rdr))
}

/// [`parse_table`] of a small log whose first line is its header and that [`plain_bytes`] holds,
/// without the csv reader (whose set-up, a state table, costs more than reading such a log): the
/// header split at the delimiter and each name trimmed (`str::trim`), which is what the csv reader
/// (no quote to honour, `Trim::All`) gives for such a line, then [`resolve`] and [`read_plain`]
/// as [`parse_table`] runs them. `None` whenever anything is not plainly valid (a setting, the
/// header, a row): [`parse_table`] then reads the log as before and gives its table or error.
fn parse_plain(text: &str, name: &str, spec: &TableSpec) -> Option<Result<Table>> {
    if text.len() >= PARALLEL_BYTES || !plain_bytes(text.as_bytes()) {
        return None;
    }
    let (line, body) = text.split_once('\n')?;
    // A byte-order mark anywhere in the header: the csv path strips one from the start of every
    // name after trimming (`,\u{feff}x` names `x` there), so such a header is left to it.
    if line.trim().is_empty() || line.trim_start().starts_with('#') || line.contains('\u{feff}') {
        return None;
    }
    let (scale, delimiter) = settings(text, name, spec).ok()?;
    if !delimiter.is_ascii() || matches!(delimiter, b'\n' | b'#') {
        return None;
    }
    let headers: Vec<String> = (line.split(delimiter as char))
        .map(|h| h.trim().to_string())
        .collect();
    if headers.iter().any(|h| h.is_empty()) {
        return None;
    }
    let prep = resolve(headers, 1, scale, delimiter, name, spec).ok()?;
    let ctx = prep.context(name, spec);
    let (rows, _) = read_plain(body, 1, &ctx)?;
    Some(finish(rows, prep, name, spec))
}

/// The unit scales and the delimiter of a log (the checks before its header is read).
fn settings(text: &str, name: &str, spec: &TableSpec) -> Result<(HashMap<String, f64>, u8)> {
    let format = &spec.format;
    let scale = match (&spec.scale, format.has_units()) {
        (Some(s), _) => s.clone(),
        (None, false) => HashMap::new(),
        (None, true) => {
            return Err(Error::Failed(
                "internal: a log format with unit overrides was used without a robot (use TableSpec::with_format)".into(),
            ))
        }
    };
    let delimiter = format.delimiter.unwrap_or_else(|| detect_delimiter(text));
    if delimiter == b',' && format.decimal == crate::io::logformat::Decimal::Comma {
        return Err(Error::input(
            Location::file(name),
            "decimal commas need a ';' or tab separator, but this log is comma-separated",
        ));
    }
    Ok((scale, delimiter))
}

/// Check a log's header (`headers`, on line `header_line`) and resolve the spec's columns: the
/// checks [`parse_table`] documents.
fn resolve(
    headers: Vec<String>,
    header_line: u64,
    scale: HashMap<String, f64>,
    delimiter: u8,
    name: &str,
    spec: &TableSpec,
) -> Result<Prepared> {
    let format = &spec.format;
    if headers.is_empty() || headers.iter().all(|h| h.is_empty()) {
        return Err(Error::input(
            Location::line(name, 1),
            "empty file: expected a header row naming the columns",
        ));
    }
    if headers.len() == 1 && format.delimiter.is_none() && headers[0].split_whitespace().count() > 1
    {
        return Err(Error::input(
            Location::line(name, header_line),
            format!(
                "the header is a single column '{}': if the fields are separated by spaces, give --delimiter space",
                headers[0]
            ),
        ));
    }
    // The header columns this command reads, directly or through the column map.
    let mut read: Vec<&str> = Vec::new();
    for (_, expr) in format.columns.entries() {
        read.extend(expr.columns());
    }
    for c in spec.required.iter().chain(&spec.optional).chain(&spec.text) {
        if format.columns.get(c).is_none() {
            read.push(c);
        }
    }
    check_unique_headers(&headers, |h| read.contains(&h), name, header_line)?;
    let find = |c: &str| headers.iter().position(|h| h == c);
    // Every column a map entry reads must exist, whether or not this command uses the entry.
    for (key, expr) in format.columns.entries() {
        for c in expr.columns() {
            if find(c).is_none() {
                return Err(Error::input(
                    Location::line(name, header_line),
                    format!(
                        "column map: {key} = {} reads column '{c}', which the header lacks; the header has {}",
                        expr.text,
                        headers.join(",")
                    ),
                ));
            }
        }
    }
    // How each wanted column is computed: terms (factor, header index) plus a constant.
    let resolve = |c: &str| -> Option<Vec<(f64, Option<usize>)>> {
        match format.columns.get(c) {
            Some(e) => Some(
                e.terms
                    .iter()
                    .map(|t| (t.coef, t.column.as_deref().and_then(find)))
                    .collect(),
            ),
            None => find(c).map(|i| vec![(1.0, Some(i))]),
        }
    };
    let mut numeric_idx = Vec::new();
    for c in &spec.required {
        match resolve(c) {
            Some(t) => numeric_idx.push((c.clone(), t)),
            None => {
                return Err(Error::input(
                    Location::line(name, header_line),
                    format!(
                        "missing column '{c}': the header has {}{}{}",
                        headers.join(","),
                        if format.columns.is_empty() {
                            String::new()
                        } else {
                            " (map it with --columns)".to_string()
                        },
                        if headers.iter().any(|h| h.contains(NOT_UTF8)) {
                            format!("; the header has {NOT_UTF8_FIX}")
                        } else {
                            String::new()
                        }
                    ),
                ))
            }
        }
    }
    for c in &spec.optional {
        if let Some(t) = resolve(c) {
            if !numeric_idx.iter().any(|(n, _)| n == c) {
                numeric_idx.push((c.clone(), t));
            }
        }
    }
    let text_idx: Vec<(String, usize)> = spec
        .text
        .iter()
        .filter_map(|c| {
            let src = format
                .columns
                .get(c)
                .and_then(Expr::as_column)
                .unwrap_or(c.as_str());
            find(src).map(|i| (c.clone(), i))
        })
        .collect();
    let scales: Vec<f64> = numeric_idx
        .iter()
        .map(|(c, _)| scale.get(c).copied().unwrap_or(1.0))
        .collect();
    Ok(Prepared {
        headers,
        numeric_idx,
        text_idx,
        scales,
        delimiter,
    })
}

/// Contiguous pieces of `body` (which starts at a line start after line `base` of the log), at
/// most `parts`, read on their own on as many threads and joined in order; the first piece's
/// error in file order is the error a single reader meets first.
fn read_pieces(body: &str, mut base: u64, parts: usize, ctx: &RowContext) -> Result<Rows> {
    let pieces = split_lines(body, parts);
    let plain = plain_bytes(body.as_bytes());
    let mut jobs = Vec::with_capacity(pieces.len());
    for piece in &pieces {
        jobs.push((*piece, base));
        base += piece.bytes().filter(|b| *b == b'\n').count() as u64;
    }
    let results: Vec<Result<Rows>> = std::thread::scope(|sc| {
        let handles: Vec<_> = jobs
            .into_iter()
            .map(|(piece, base)| {
                sc.spawn(move || {
                    if let Some((rows, _)) = plain.then(|| read_plain(piece, base, ctx)).flatten() {
                        return Ok(rows);
                    }
                    let rdr = ctx
                        .reader()
                        .has_headers(false)
                        .flexible(true)
                        .from_reader(piece.as_bytes());
                    read_rows(rdr, piece.as_bytes(), base, ctx)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    Err(Error::Failed(
                        "internal: a log-reading thread failed".into(),
                    ))
                })
            })
            .collect()
    });
    let mut all = Rows::new(ctx);
    for r in results {
        all.append(r?);
    }
    Ok(all)
}

/// The table of the rows read with the header `prep`: rotation vectors turned into roll, pitch,
/// yaw when the format says so.
fn finish(mut rows: Rows, prep: Prepared, name: &str, spec: &TableSpec) -> Result<Table> {
    let format = &spec.format;
    let Prepared {
        headers,
        numeric_idx,
        text_idx,
        ..
    } = prep;
    let numeric = &mut rows.numeric;
    let lines = &rows.lines;
    if format.orientation == Orientation::RotVec {
        let col = |c: &str| numeric_idx.iter().position(|(n, _)| n == c);
        if let (Some(a), Some(b), Some(c)) = (col("rx"), col("ry"), col("rz")) {
            let u = spec.units.ok_or_else(|| {
                Error::Failed(
                    "internal: a rotation-vector log format was used without units (use TableSpec::with_format)".into(),
                )
            })?;
            let rows: Vec<[f64; 3]> = (0..lines.len())
                .map(|i| {
                    let v = nalgebra::Vector3::new(
                        u.ang_in(numeric[a][i]),
                        u.ang_in(numeric[b][i]),
                        u.ang_in(numeric[c][i]),
                    );
                    crate::kinematics::rpy_from_matrix(nalgebra::Rotation3::new(v).matrix())
                })
                .collect();
            for (k, col) in [a, b, c].into_iter().enumerate() {
                numeric[col] = rows.iter().map(|r| u.ang_out(r[k])).collect();
            }
        }
    }
    Ok(Table {
        source: name.to_string(),
        mapped: format
            .columns
            .entries()
            .iter()
            .map(|(k, _)| k.clone())
            .collect(),
        headers,
        numeric: numeric_idx
            .into_iter()
            .map(|(c, _)| c)
            .zip(rows.numeric)
            .collect(),
        text: text_idx
            .into_iter()
            .map(|(c, _)| c)
            .zip(rows.texts)
            .collect(),
        lines: rows.lines,
        raw: rows.raw,
    })
}

/// Smallest body (bytes) read on several cores: below it a second thread costs more than it
/// saves.
const PARALLEL_BYTES: usize = 4 << 20;

/// How a numeric column is computed: terms (factor, header index, or none for a constant).
type Terms = Vec<(f64, Option<usize>)>;

/// What reading a log's rows needs to know (see [`parse_table`]).
struct RowContext<'a> {
    name: &'a str,
    headers: &'a [String],
    numeric: &'a [(String, Terms)],
    scales: &'a [f64],
    text: &'a [(String, usize)],
    keep_raw: bool,
    decimal: crate::io::logformat::Decimal,
    delimiter: u8,
}

impl RowContext<'_> {
    /// The csv reader settings of every log.
    fn reader(&self) -> csv::ReaderBuilder {
        let mut b = csv::ReaderBuilder::new();
        b.delimiter(self.delimiter)
            .trim(csv::Trim::All)
            .comment(Some(b'#'));
        b
    }
}

/// The rows of a log (or of a piece of it), column by column.
struct Rows {
    numeric: Vec<Vec<f64>>,
    texts: Vec<TextColumn>,
    lines: Vec<u64>,
    raw: Vec<csv::StringRecord>,
}

impl Rows {
    fn new(ctx: &RowContext) -> Rows {
        Rows {
            numeric: vec![Vec::new(); ctx.numeric.len()],
            texts: vec![TextColumn::new(); ctx.text.len()],
            lines: Vec::new(),
            raw: Vec::new(),
        }
    }
    /// Room for `n` more rows, each text column's bytes estimated from its rows so far.
    fn reserve(&mut self, n: usize) {
        for a in &mut self.numeric {
            a.reserve(n);
        }
        for a in &mut self.texts {
            let per_row = a.text_len().div_ceil(a.len().max(1));
            a.reserve(n, per_row.saturating_mul(n));
        }
        self.lines.reserve(n);
    }
    fn append(&mut self, mut other: Rows) {
        for (a, b) in self.numeric.iter_mut().zip(&mut other.numeric) {
            a.append(b);
        }
        for (a, b) in self.texts.iter_mut().zip(&mut other.texts) {
            a.append(b);
        }
        self.lines.append(&mut other.lines);
        self.raw.append(&mut other.raw);
    }
}

/// Whether the rows after the header that `rdr` has read may be read in pieces on several
/// cores, and if so where they start (a line start) and into how many pieces: a large body
/// without quotes (a quoted field may hold a line end), and a decimal mark that cannot change
/// meaning between rows (`--decimal auto` with a `;` or tab separator remembers the first mark
/// it sees, so it is read in order).
fn parallel_body(text: &str, rdr: &csv::Reader<&[u8]>, ctx: &RowContext) -> Option<(usize, usize)> {
    if text.len() < PARALLEL_BYTES {
        return None;
    }
    let threads = crate::parallel::threads();
    if threads <= 1
        || (ctx.decimal == crate::io::logformat::Decimal::Auto && ctx.delimiter != b',')
        || text.as_bytes().contains(&b'"')
    {
        return None;
    }
    Some((body_start(text.as_bytes(), rdr)?, threads))
}

/// The line start after the header that `rdr`, a reader of `b`, has read; `None` when the
/// header does not end with a line end.
fn body_start(b: &[u8], rdr: &csv::Reader<&[u8]>) -> Option<usize> {
    let at = rdr.position().byte() as usize;
    if at > 0 && at <= b.len() && b[at - 1] == b'\n' {
        Some(at)
    } else if at < b.len() && b[at] == b'\n' {
        Some(at + 1)
    } else {
        None
    }
}

/// `text` cut into at most `parts` pieces of about equal length, each ending after a line end
/// (the last at the end of `text`).
fn split_lines(text: &str, parts: usize) -> Vec<&str> {
    let mut from = 0;
    split_byte_lines(text.as_bytes(), parts)
        .into_iter()
        .map(|p| {
            from += p.len();
            &text[from - p.len()..from]
        })
        .collect()
}

/// Read every row of `rdr`, a reader of `body` positioned after the header, checking each as
/// [`parse_table`] documents; `body` starts after line `line_base` of the log. A row's line is
/// counted from the line ends before it, comment lines included (the csv reader's own count
/// leaves them out). Fields are read as bytes and parsed in place: no field is copied unless
/// it is a text column or the raw rows are kept.
fn read_rows(
    mut rdr: csv::Reader<&[u8]>,
    body: &[u8],
    line_base: u64,
    ctx: &RowContext,
) -> Result<Rows> {
    let (mut counted_to, mut line_at) = (0usize, 1u64);
    let name = ctx.name;
    let headers = ctx.headers;
    let mut numbers = NumberReader::new(ctx.decimal, ctx.delimiter);
    let mut out = Rows::new(ctx);
    let mut rec = csv::ByteRecord::new();
    // The csv reader trims ASCII white space; a text log may hold other white space (as
    // `str::trim` sees it), which a field loses too.
    fn field(rec: &csv::ByteRecord, i: usize) -> &str {
        std::str::from_utf8(&rec[i]).unwrap_or("").trim()
    }
    loop {
        match rdr.read_byte_record(&mut rec) {
            Ok(false) => break,
            Ok(true) => {}
            Err(e) => return Err(csv_error(&e, name)),
        }
        // The reader's position is where it began, before the comment and empty lines it
        // skipped: the row starts after them.
        let mut start = rec
            .position()
            .map_or(counted_to, |p| p.byte() as usize)
            .clamp(counted_to, body.len());
        while start < body.len() && (body[start] == b'#' || body[start] == b'\n') {
            start += body[start..]
                .iter()
                .position(|b| *b == b'\n')
                .map_or(body.len() - start, |n| n + 1);
        }
        // A comment on the last line without a line end comes back from the csv reader as a
        // one-field record (BurntSushi/rust-csv#363): nothing of the row is left once the
        // comment lines are skipped, so it is a comment, as it is on any other line.
        if start >= body.len() {
            break;
        }
        line_at += body[counted_to..start]
            .iter()
            .filter(|b| **b == b'\n')
            .count() as u64;
        counted_to = start;
        let line = line_base + line_at;
        // A reader of the whole log refuses a wrong field count before it skips a blank line.
        // (a whitespace-only line is one field: blank only in a one-column log).
        if rec.len() != headers.len() {
            return Err(Error::FieldCount {
                location: Location::line(name, line),
                expected: headers.len(),
                found: rec.len(),
            });
        }
        if rec.len() == 1 && field(&rec, 0).is_empty() {
            continue; // blank line
        }
        let not_utf8 =
            |i: usize| Error::input(Location::at(name, line, headers[i].as_str()), NOT_UTF8_FIX);
        if ctx.keep_raw {
            if let Some(i) = (0..rec.len()).find(|&i| field(&rec, i).contains(NOT_UTF8)) {
                return Err(not_utf8(i));
            }
        }
        for (k, (_, terms)) in ctx.numeric.iter().enumerate() {
            let mut v = 0.0;
            for (coef, idx) in terms {
                v += match idx {
                    None => *coef,
                    Some(i) => {
                        let f = field(&rec, *i);
                        if f.contains(NOT_UTF8) {
                            return Err(not_utf8(*i));
                        }
                        let col = headers[*i].as_str();
                        coef * numbers.parse(f, || Location::at(name, line, col))?
                    }
                };
            }
            v *= ctx.scales[k];
            if !v.is_finite() {
                return Err(Error::input(
                    Location::at(name, line, ctx.numeric[k].0.as_str()),
                    "the value is not a finite number",
                ));
            }
            out.numeric[k].push(v);
        }
        for (k, (_, i)) in ctx.text.iter().enumerate() {
            let f = field(&rec, *i);
            if f.contains(NOT_UTF8) {
                return Err(not_utf8(*i));
            }
            out.texts[k].push(f);
        }
        out.lines.push(line);
        if ctx.keep_raw {
            let mut raw = csv::StringRecord::from_byte_record(rec.clone()).map_err(|e| {
                Error::input(Location::line(name, line), format!("not UTF-8 text: {e}"))
            })?;
            raw.trim();
            out.raw.push(raw);
        }
    }
    Ok(out)
}

/// The rows of `body` (which starts at a line start after line `line_base` of the log, and has
/// no quote and no CR: [`plain_bytes`]) and its number of line ends, read without the csv
/// reader: lines split at LF, fields at the delimiter, a line that is empty or starts with `#`
/// skipped, each field trimmed of white space, which is what the csv reader (comment `#`, no
/// quote to honour, [`csv::Trim::All`]) followed by [`read_rows`]'s own trim gives for such text.
/// Every number goes through the same [`NumberReader`] and sum as in [`read_rows`], so the
/// values are the same bits. `None` on the first row that is not plainly valid (a field count,
/// number or text field that [`read_rows`] refuses, a U+FFFD), and when the raw rows are kept:
/// the caller reads `body` with [`read_rows`] instead, which gives the same rows or the error
/// with its message.
fn read_plain(body: &str, line_base: u64, ctx: &RowContext) -> Option<(Rows, u64)> {
    if ctx.keep_raw || !ctx.delimiter.is_ascii() || matches!(ctx.delimiter, b'\n' | b'#') {
        return None;
    }
    let delimiter = ctx.delimiter;
    // Only a field with a byte beyond ASCII can hold U+FFFD (the lenient decoding's mark).
    let ascii = body.is_ascii();
    let width = ctx.headers.len();
    let mut numbers = NumberReader::new(ctx.decimal, ctx.delimiter);
    let mut out = Rows::new(ctx);
    let mut fields: Vec<&str> = Vec::with_capacity(width);
    let mut newlines = 0u64;
    for (k, l) in body.split('\n').enumerate() {
        newlines = k as u64;
        let line = line_base + 1 + newlines;
        if l.is_empty() || l.as_bytes()[0] == b'#' {
            continue;
        }
        // The fields: one byte loop over the line (a search per field costs more on fields
        // of a dozen bytes); each cut is at an ASCII byte, so at a character boundary.
        fields.clear();
        let mut from = 0;
        for (j, &c) in l.as_bytes().iter().enumerate() {
            if c == delimiter {
                fields.push(l[from..j].trim());
                from = j + 1;
            }
        }
        fields.push(l[from..].trim());
        if fields.len() != width {
            return None;
        }
        if width == 1 && fields[0].is_empty() {
            continue; // blank line
        }
        if !ascii && fields.iter().any(|f| f.contains(NOT_UTF8)) {
            return None;
        }
        for (k, (_, terms)) in ctx.numeric.iter().enumerate() {
            let mut v = 0.0;
            for (coef, idx) in terms {
                v += match idx {
                    None => *coef,
                    Some(i) => {
                        let col = ctx.headers[*i].as_str();
                        coef * numbers
                            .parse(fields[*i], || Location::at(ctx.name, line, col))
                            .ok()?
                    }
                };
            }
            v *= ctx.scales[k];
            if !v.is_finite() {
                return None;
            }
            out.numeric[k].push(v);
        }
        for (k, (_, i)) in ctx.text.iter().enumerate() {
            out.texts[k].push(fields[*i]);
        }
        out.lines.push(line);
    }
    Some((out, newlines))
}

/// A `csv` reader error as kincal's: the file and line, a wrong field count with both counts,
/// text that is not UTF-8, a read failure, or malformed CSV.
pub(crate) fn csv_error(e: &csv::Error, name: &str) -> Error {
    let line = e.position().map_or(1, |p| p.line());
    match e.kind() {
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => Error::FieldCount {
            location: Location::line(name, line),
            expected: *expected_len as usize,
            found: *len as usize,
        },
        csv::ErrorKind::Utf8 { .. } => Error::input(
            Location::line(name, line),
            "not UTF-8 text: expected a CSV file",
        ),
        csv::ErrorKind::Io(err) => Error::Io {
            path: name.to_string(),
            source: std::io::Error::new(err.kind(), err.to_string()),
        },
        _ => Error::input(Location::line(name, line), format!("malformed CSV: {e}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crlf_becomes_lf_across_reads_and_a_lone_cr_stays() {
        /// Hands out one byte per read, so that every CR ends a read.
        struct ByteAtATime<'a>(&'a [u8]);
        impl Read for ByteAtATime<'_> {
            fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
                match self.0.split_first() {
                    Some((b, rest)) if !out.is_empty() => {
                        out[0] = *b;
                        self.0 = rest;
                        Ok(1)
                    }
                    _ => Ok(0),
                }
            }
        }
        let mut text = String::new();
        LfLines::new(ByteAtATime(b"a,b\r\n1,2\r\n\r\nx\ry\r"))
            .read_to_string(&mut text)
            .unwrap();
        assert_eq!(text, "a,b\n1,2\n\nx\ry\r");
    }

    #[test]
    fn text_that_is_not_utf8_is_named_with_its_line() {
        let e = decode_text(b"a\nb\n\xB0\n".to_vec(), "f.toml", Decoding::Strict)
            .unwrap_err()
            .to_string();
        assert!(e.contains("f.toml:3") && e.contains("Windows-1252"), "{e}");
        let t = decode_text(b"a\n\xB0\n".to_vec(), "f.csv", Decoding::Lenient).unwrap();
        assert_eq!(t, "a\n\u{FFFD}\n");
        let e = decode_text(b"\xFE\xFFx".to_vec(), "f.csv", Decoding::Lenient)
            .unwrap_err()
            .to_string();
        assert!(e.contains("UTF-16 big-endian"), "{e}");
        assert_eq!(
            decode_text(b"\xEF\xBB\xBFq1\n".to_vec(), "f.csv", Decoding::Strict).unwrap(),
            "q1\n"
        );
    }

    #[test]
    fn reads_columns_in_any_order() {
        let t = parse_table(
            "id,q2,q1,x\na,2,1,5\nb,4,3,6\n",
            "t.csv",
            &TableSpec::required(&["q1", "q2"])
                .optional(&["x", "y"])
                .text(&["id"]),
        )
        .unwrap();
        assert_eq!(t.col("q1"), &[1.0, 3.0]);
        assert_eq!(t.col("q2"), &[2.0, 4.0]);
        assert_eq!(t.get("x"), Some(&[5.0, 6.0][..]));
        assert!(t.get("y").is_none());
        assert_eq!(t.text_col("id").unwrap(), &["a", "b"]);
        assert_eq!(t.lines, vec![2, 3]);
        assert_eq!(t.joint_columns(), 2);
    }

    #[test]
    fn a_large_log_read_in_pieces_is_read_as_one() {
        // Over PARALLEL_BYTES, with a comment, a blank line and text columns in the body.
        let mut text = String::from("# a comment\nid,q1,q2,x\n");
        let mut expect = Vec::new();
        let mut line = 2u64;
        let mut i = 0u64;
        while text.len() < PARALLEL_BYTES + (1 << 20) {
            line += 1;
            if i % 50_000 == 7 && expect.last().is_some_and(|e: &(u64, f64)| e.0 + 1 == line) {
                text.push_str("# note\n");
                continue;
            }
            if i % 70_000 == 9 {
                text.push('\n');
                i += 1;
                continue;
            }
            let v = i as f64 * 0.001 - 17.25;
            text.push_str(&format!("r{i}, {v},{},{}\n", -v, i));
            expect.push((line, v));
            i += 1;
        }
        let spec = TableSpec::required(&["q1", "q2"])
            .optional(&["x"])
            .text(&["id"]);
        let t = parse_table(&text, "big.csv", &spec).unwrap();
        assert_eq!(t.len(), expect.len());
        for (k, (line, v)) in expect.iter().enumerate() {
            assert_eq!(
                (t.lines[k], t.col("q1")[k], t.col("q2")[k]),
                (*line, *v, -v)
            );
        }
        assert_eq!(
            t.text_col("id").unwrap()[expect.len() - 1],
            format!("r{}", i - 1)
        );
        // Errors in both halves: the first in file order is reported, with its line.
        let lines: Vec<&str> = text.lines().collect();
        let late = lines.len() * 3 / 4;
        let early = lines.len() / 3;
        for bad in [vec![late], vec![early, late]] {
            let mut t = lines.clone();
            for &b in &bad {
                t[b] = "x,abc,1,2";
            }
            let e = parse_table(&(t.join("\n") + "\n"), "big.csv", &spec)
                .unwrap_err()
                .to_string();
            assert!(e.starts_with(&format!("big.csv:{} ", bad[0] + 1)), "{e}");
            let mut t = lines.clone();
            t[bad[0]] = "x,1,2";
            let e = parse_table(&(t.join("\n") + "\n"), "big.csv", &spec)
                .unwrap_err()
                .to_string();
            assert!(
                e.starts_with(&format!("big.csv:{}:", bad[0] + 1))
                    && e.contains("expected 4 fields"),
                "{e}"
            );
        }
    }

    /// A log over [`PARALLEL_BYTES`] with comments, blank lines and a text column in its body.
    fn big_log() -> String {
        let mut text = String::from("# a comment\nid,q1,q2,x\n");
        let mut i = 0u64;
        while text.len() < PARALLEL_BYTES + (1 << 20) {
            match i % 40_000 {
                7 => text.push_str("# note\n"),
                9 => text.push('\n'),
                _ => {}
            }
            let v = i as f64 * 0.001 - 17.25;
            text.push_str(&format!("r{i}, {v},{},{}\n", -v, i));
            i += 1;
        }
        text
    }

    #[test]
    fn a_large_file_read_in_chunks_is_read_as_one() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("big.csv");
        let text = big_log();
        let spec = TableSpec::required(&["q1", "q2"])
            .optional(&["x"])
            .text(&["id"]);
        let chunked = |t: &str| {
            std::fs::write(&path, t).unwrap();
            read_file_in_chunks(&path, "big.csv", &spec, 1 << 20)
        };
        let whole = parse_table(&text, "big.csv", &spec).unwrap();
        let t = chunked(&text).unwrap().expect("read in chunks");
        assert_eq!(t.len(), whole.len());
        assert_eq!(t.lines, whole.lines);
        assert_eq!(t.headers, whole.headers);
        for c in ["q1", "q2", "x"] {
            assert_eq!(t.col(c), whole.col(c), "{c}");
        }
        assert_eq!(t.text_col("id"), whole.text_col("id"));
        // An error in a late chunk, or in two chunks: the first in file order, with its line.
        let lines: Vec<&str> = text.lines().collect();
        for bad in [
            vec![lines.len() - 2],
            vec![lines.len() / 3, lines.len() - 2],
        ] {
            for row in ["x,abc,1,2", "x,1,2", "x,1,2,3,4"] {
                let mut l = lines.clone();
                for &b in &bad {
                    l[b] = row;
                }
                let t = l.join("\n") + "\n";
                let expect = parse_table(&t, "big.csv", &spec).unwrap_err().to_string();
                assert!(
                    expect.starts_with(&format!("big.csv:{}", bad[0] + 1)),
                    "{expect}"
                );
                assert_eq!(chunked(&t).unwrap_err().to_string(), expect);
            }
        }
        // What a chunk cannot hold as it is: the whole file is read instead.
        let last = lines.len() - 1;
        for (row, why) in [
            ("\"r\",1,2,3", "quote"),
            ("r,1,2,3\r", "CR"),
            ("r,\u{b0}1,2,3", ""),
        ] {
            let mut l = lines.clone();
            l[last] = row;
            let t = l.join("\n") + "\n";
            if why.is_empty() {
                // Not UTF-8 in the last chunk (Windows-1252 degree sign).
                let mut b = t.into_bytes();
                let at = b.len() - 8;
                b.splice(at..at + 2, [0xB0]);
                std::fs::write(&path, &b).unwrap();
                let r = read_file_in_chunks(&path, "big.csv", &spec, 1 << 20).unwrap();
                assert!(r.is_none());
            } else {
                assert!(chunked(&t).unwrap().is_none(), "{why}");
            }
        }
        assert!(chunked(&("\u{feff}".to_string() + &text))
            .unwrap()
            .is_none());
        assert!(chunked(&text[..1000]).unwrap().is_none(), "small");
    }

    /// The body's rows by [`read_plain`] (`None` when it declines) and by the csv reader
    /// ([`read_rows`]), with `spec`.
    fn plain_and_csv(text: &str, spec: &TableSpec) -> (Option<Rows>, Result<Rows>) {
        let (prep, rdr) = prepare(text, "t.csv", spec).unwrap();
        let ctx = prep.context("t.csv", spec);
        let start = body_start(text.as_bytes(), &rdr).expect("a header line end");
        let base = text[..start].bytes().filter(|b| *b == b'\n').count() as u64;
        let plain = read_plain(&text[start..], base, &ctx).map(|(rows, newlines)| {
            assert_eq!(newlines, text[start..].matches('\n').count() as u64);
            rows
        });
        (plain, read_rows(rdr, text.as_bytes(), 0, &ctx))
    }

    /// Same rows: every number bit for bit, every text field, every line.
    fn same_rows(a: &Rows, b: &Rows) -> bool {
        let bits = |r: &Rows| -> Vec<Vec<u64>> {
            r.numeric
                .iter()
                .map(|c| c.iter().map(|v| v.to_bits()).collect())
                .collect()
        };
        bits(a) == bits(b) && a.texts == b.texts && a.lines == b.lines
    }

    #[test]
    fn a_small_plain_log_reads_as_the_csv_reader_reads_it() {
        use crate::io::logformat::Decimal;
        let spec = TableSpec::required(&["q1", "q2"])
            .optional(&["x"])
            .text(&["id"]);
        let with = |f: LogFormat| {
            let mut s = spec.clone();
            s.format = f;
            s
        };
        let semi = with(LogFormat {
            delimiter: Some(b';'),
            decimal: Decimal::Comma,
            ..Default::default()
        });
        let tab = with(LogFormat {
            delimiter: Some(b'\t'),
            ..Default::default()
        });
        let read = |text: &str, s: &TableSpec| {
            let (prep, rdr) = prepare(text, "t.csv", s).unwrap();
            let ctx = prep.context("t.csv", s);
            let rows = read_rows(rdr, text.as_bytes(), 0, &ctx).unwrap();
            finish(rows, prep, "t.csv", s).unwrap()
        };
        let same = |a: &Table, b: &Table| {
            let bits = |t: &Table| -> Vec<(String, Vec<u64>)> {
                let mut b: Vec<(String, Vec<u64>)> = (t.numeric.iter())
                    .map(|(c, v)| (c.clone(), v.iter().map(|x| x.to_bits()).collect()))
                    .collect();
                b.sort();
                b
            };
            a.headers == b.headers
                && bits(a) == bits(b)
                && a.text == b.text
                && a.lines == b.lines
                && a.mapped == b.mapped
                && a.source == b.source
        };
        let cases: Vec<(TableSpec, &str)> = vec![
            (
                spec.clone(),
                " id , q1,q2 ,x\u{a0}\na,1.5,-2e3,+4\n\n# c\nb,1,2,3",
            ),
            (spec.clone(), "q2,extra,q1\n1,\u{b0},2\n#x\n3,,4\n"),
            (spec.clone(), "q1,q2\n1,2\n"),
            (semi, "id;q1;q2;x\na;1,5;-2,25; 3\nb;4;5;6\n"),
            (tab, "id\tq1\tq2\na\t1\t2\n"),
        ];
        for (s, text) in &cases {
            let plain = parse_plain(text, "t.csv", s)
                .unwrap_or_else(|| panic!("declined {text:?}"))
                .unwrap();
            assert!(same(&plain, &read(text, s)), "{text:?}");
        }
        // Declined (read as before, with its table or its message): a header after a comment
        // or a blank line, with an empty name, a byte-order mark, a duplicate, a missing
        // column, and rows the plain reader declines.
        for text in [
            "# head\nid,q1,q2\n1,2,3\n",
            "\nq1,q2\n1,2\n",
            "q1,,q2\n1,2,3\n",
            "\u{feff}q1,q2\n1,2\n",
            "q1,q2, \u{feff}x\n1,2,3\n",
            "q1,q1,q2\n1,2,3\n",
            "q1,x\n1,2\n",
            "q1,q2\n1,abc\n",
            "q1,q2",
            "q1,\"q2\"\n1,2\n",
        ] {
            assert!(parse_plain(text, "t.csv", &spec).is_none(), "{text:?}");
        }
    }

    #[test]
    fn the_plain_reader_reads_what_the_csv_reader_reads() {
        use crate::io::logformat::Decimal;
        let spec = TableSpec::required(&["q1", "q2"])
            .optional(&["x"])
            .text(&["id"]);
        let semi = |decimal| LogFormat {
            delimiter: Some(b';'),
            decimal,
            ..Default::default()
        };
        let space = LogFormat {
            delimiter: Some(b' '),
            ..Default::default()
        };
        let sum = LogFormat {
            columns: crate::io::ColumnMap::parse("q2=a-b,x=c").unwrap(),
            ..Default::default()
        };
        let with = |f: &LogFormat| {
            let mut s = spec.clone();
            s.format = f.clone();
            s
        };
        let cases: Vec<(TableSpec, &str)> = vec![
            // White space of every kind around fields, comments, blank lines, no final LF.
            (spec.clone(), "# head\nid,q1,q2,x\n a b ,\t1.5 ,\u{b}-2e3\u{c},+4\n\n# c,1\n #x,1,2,3\n\u{e9},1e-300,.5,7"),
            (spec.clone(), "id,q2,x,q1,extra\nr1,1,2,3,\u{b0}\nr2,-0,0.0,-0.0,\n"),
            (spec.clone(), "q1,q2\n1,2\n"),
            // A comment on the last line without a line end (with fields or without).
            (spec.clone(), "id,q1,q2,x\na,1,2,3\n#end"),
            (spec.clone(), "id,q1,q2,x\na,1,2,3\n\n# a,b,c,d"),
            (with(&semi(Decimal::Comma)), "id;q1;q2;x\na;1,5;-2,25; 3\nb;4;5;6\n"),
            (with(&semi(Decimal::Auto)), "id;q1;q2;x\na;1,5;-2,25;3\n"),
            (with(&space), "id q1 q2 x\na 1.5 2 3\nb 4 5 6\n"),
            (with(&sum), "id,q1,a,b,c\nr,1,0.1,0.7,3\n"),
        ];
        for (s, text) in &cases {
            let (plain, csv) = plain_and_csv(text, s);
            let plain = plain.unwrap_or_else(|| panic!("declined {text:?}"));
            assert!(same_rows(&plain, &csv.unwrap()), "{text:?}");
        }
        // A one-column log: a line of white space is a blank line.
        let one = TableSpec::required(&["q1"]);
        let (plain, csv) = plain_and_csv("q1\n1\n  \t\n2\n", &one);
        assert!(same_rows(&plain.unwrap(), &csv.unwrap()));
        // What the csv reader refuses, the plain reader declines (the caller then reads the body
        // with the csv reader, for its message); so it does a replaced byte in a field it uses.
        for text in [
            "id,q1,q2,x\na,1,2\n",
            "id,q1,q2,x\na,1,2,3,4\n",
            "id,q1,q2,x\na,1,abc,3\n",
            "id,q1,q2,x\na,1,,3\n",
            "id,q1,q2,x\na,1,inf,3\n",
            "id,q1,q2,x\na,1,1e999,3\n",
            "id,q1,q2,x\na,1,2.5.1,3\n",
            "id,q1,q2,x\na,1,2,3\n   \n",
            "id,q1,q2,x\n\u{fffd},1,2,3\n",
        ] {
            let (plain, csv) = plain_and_csv(text, &spec);
            assert!(plain.is_none(), "{text:?}");
            assert!(csv.is_err(), "{text:?}");
        }
        let (plain, csv) = plain_and_csv("id;q1;q2;x\na;1,5;2.5;3\n", &with(&semi(Decimal::Auto)));
        assert!(plain.is_none() && csv.is_err());
        // The raw rows are the csv reader's to keep.
        let (plain, _) = plain_and_csv("id,q1,q2,x\na,1,2,3\n", &spec.clone().raw());
        assert!(plain.is_none());
        // A large log, as parse_table reads it (in pieces, on all cores), against one csv reader.
        let text = big_log();
        let (plain, csv) = plain_and_csv(&text, &spec);
        let csv = csv.unwrap();
        assert!(same_rows(&plain.unwrap(), &csv));
        let t = parse_table(&text, "t.csv", &spec).unwrap();
        assert_eq!(t.lines, csv.lines);
        assert_eq!(t.col("q2"), &csv.numeric[1][..]);
        assert_eq!(t.text_col("id"), Some(&csv.texts[0]));
    }

    #[test]
    fn errors_name_line_and_column() {
        let spec = TableSpec::required(&["q1"]);
        let e = parse_table("q1,q2\n1,2\nnan,3\n", "t.csv", &spec)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("t.csv:3") && e.contains("q1") && e.contains("finite"),
            "{e}"
        );
        let e = parse_table("q1,q2\n1,2\n1\n", "t.csv", &spec)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("t.csv:3") && e.contains("expected 2 fields"),
            "{e}"
        );
        let e = parse_table("q2\n1\n", "t.csv", &spec)
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing column 'q1'"), "{e}");
        let e = parse_table("q1\nabc\n", "t.csv", &spec)
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.csv:2") && e.contains("'abc'"), "{e}");
    }
}
