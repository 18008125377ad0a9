//! Pagination of the List RPCs, AIP-158 style: `page_size` (0 means
//! [`DEFAULT_PAGE_SIZE`], above [`MAX_PAGE_SIZE`] is read as the maximum,
//! negative is INVALID_ARGUMENT) and an opaque `page_token` that a response
//! hands out as `next_page_token` (empty on the last page).
//!
//! A list is ordered by a stable key (a map's creation number, a flight's
//! id) and a token is the key of the last item returned, so a page starts
//! right after it whatever was created or deleted in between: nothing is
//! listed twice and nothing that existed for the whole walk is skipped. The
//! token also names what it lists (the RPC and its filter), so a token of
//! another request is refused instead of silently listing the wrong thing.
//! Tokens are hex, to say "do not parse me" rather than to hide anything.

use super::status::ServiceError;
use tig_core::map::echo;

/// Items per page when the request says 0.
pub const DEFAULT_PAGE_SIZE: usize = 100;
/// The most items one page holds; a larger `page_size` is read as this.
pub const MAX_PAGE_SIZE: usize = 1000;

/// The format version inside every token, so a later format can refuse
/// (rather than misread) tokens of this one.
const TOKEN_VERSION: &str = "v1";

/// One page request, validated: how many items, and the key of the last
/// item of the previous page.
#[derive(Debug, Clone, PartialEq)]
pub struct PageRequest<K> {
    pub size: usize,
    pub after: Option<K>,
}

impl<K: Ord> PageRequest<K> {
    /// The page of `sorted` (ascending by `key`, keys unique) after the
    /// cursor, and the key to continue after when more items remain.
    pub fn select<T>(
        &self,
        sorted: impl IntoIterator<Item = T>,
        key: impl Fn(&T) -> K,
    ) -> (Vec<T>, Option<K>) {
        let mut rest = sorted.into_iter().filter(|t| self.after.as_ref().is_none_or(|a| key(t) > *a));
        let page: Vec<T> = rest.by_ref().take(self.size).collect();
        let more = rest.next().is_some();
        let next = if more { page.last().map(&key) } else { None };
        (page, next)
    }
}

/// Validates `page_size` and `page_token` of a request listing `scope` (the
/// RPC and its filter, e.g. `ListFlights map=m`); `parse_key` reads the key
/// back from the token.
pub fn page_request<K>(
    page_size: i32,
    page_token: &str,
    scope: &str,
    parse_key: impl Fn(&str) -> Option<K>,
) -> Result<PageRequest<K>, ServiceError> {
    let size = match usize::try_from(page_size) {
        Ok(0) => DEFAULT_PAGE_SIZE,
        Ok(n) => n.min(MAX_PAGE_SIZE),
        Err(_) => {
            return Err(ServiceError::invalid(
                "page_size",
                format!(
                    "must be >= 0 (0 means {DEFAULT_PAGE_SIZE}, at most {MAX_PAGE_SIZE}), got {page_size}"
                ),
            ))
        }
    };
    if page_token.is_empty() {
        return Ok(PageRequest { size, after: None });
    }
    let malformed = || {
        ServiceError::invalid(
            "page_token",
            "is not a next_page_token this server issued: pass it back unchanged, or empty for the first page",
        )
    };
    let payload = decode_hex(page_token).ok_or_else(malformed)?;
    let (version, rest) = payload.split_once('\n').ok_or_else(malformed)?;
    // The key is last and never holds a newline; the scope may (an
    // unvalidated filter), so split at the last one.
    let (token_scope, key) = rest.rsplit_once('\n').ok_or_else(malformed)?;
    if version != TOKEN_VERSION {
        return Err(malformed());
    }
    if token_scope != scope {
        return Err(ServiceError::invalid(
            "page_token",
            format!(
                "was issued for another request ({}), not this one ({}): keep the other \
                 fields of the first request, or start again with an empty page_token",
                echo(token_scope),
                echo(scope)
            ),
        ));
    }
    let after = parse_key(key).ok_or_else(malformed)?;
    Ok(PageRequest { size, after: Some(after) })
}

/// The token of the page that follows the item with `key`.
pub fn page_token(scope: &str, key: &str) -> String {
    encode_hex(&format!("{TOKEN_VERSION}\n{scope}\n{key}"))
}

fn encode_hex(s: &str) -> String {
    s.bytes().map(|b| format!("{b:02x}")).collect()
}

fn decode_hex(s: &str) -> Option<String> {
    if !s.len().is_multiple_of(2) || !s.is_ascii() {
        return None;
    }
    let bytes = (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).ok())
        .collect::<Option<Vec<u8>>>()?;
    String::from_utf8(bytes).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn numbers(size: i32, token: &str) -> Result<PageRequest<u64>, ServiceError> {
        page_request(size, token, "ListMaps", |k| k.parse().ok())
    }

    #[test]
    fn sizes_default_cap_and_refuse_negatives() {
        assert_eq!(numbers(0, "").unwrap(), PageRequest { size: DEFAULT_PAGE_SIZE, after: None });
        assert_eq!(numbers(7, "").unwrap().size, 7);
        assert_eq!(numbers(i32::MAX, "").unwrap().size, MAX_PAGE_SIZE);
        let e = numbers(-1, "").unwrap_err();
        assert!(e.to_string().starts_with("page_size: must be >= 0"), "{e}");
    }

    #[test]
    fn pages_walk_a_list_once_and_end_with_no_token() {
        let items: Vec<u64> = (1..=7).collect();
        let mut after = None;
        let mut seen = Vec::new();
        let mut pages = 0;
        loop {
            let (page, next) = PageRequest { size: 3, after }.select(items.clone(), |&i| i);
            seen.extend(page);
            pages += 1;
            match next {
                Some(k) => after = Some(k),
                None => break,
            }
        }
        assert_eq!((seen, pages), (items, 3));
        // A page that ends exactly at the last item says there is no more.
        let (page, next) = PageRequest { size: 7, after: None }.select(1..=7u64, |&i| i);
        assert_eq!((page.len(), next), (7, None));
    }

    #[test]
    fn tokens_round_trip_and_refuse_garbage_and_other_requests() {
        let t = page_token("ListMaps", "41");
        assert_eq!(numbers(5, &t).unwrap(), PageRequest { size: 5, after: Some(41) });
        for bad in ["zz", "abc", "ü1", &encode_hex("v1\nListMaps"), &encode_hex("v0\nListMaps\n4")] {
            let e = numbers(5, bad).unwrap_err();
            assert!(e.to_string().starts_with("page_token: is not a next_page_token"), "{bad}: {e}");
        }
        assert!(numbers(5, &page_token("ListMaps", "not a number")).is_err());
        let other = page_token("ListFlights map=m", "f1");
        let e = numbers(5, &other).unwrap_err();
        assert!(e.to_string().starts_with("page_token: was issued for another request"), "{e}");
    }
}
