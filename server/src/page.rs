//! Lists: `{"items": [...], "next": cursor_or_null}`, and the page size a client may ask for.

use serde::Serialize;

use crate::limits::{DEFAULT_PAGE, MAX_PAGE};
use crate::problem::ApiError;

/// One page of a list. `next` is the `after` value of the following page, `null` on the last.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Page<T> {
    pub items: Vec<T>,
    pub next: Option<String>,
}

impl<T> Page<T> {
    /// The whole list in one page.
    #[must_use]
    pub fn all(items: Vec<T>) -> Self {
        Self { items, next: None }
    }

    /// A page from `fetched`, which the caller asked for with one row more than `limit`: the
    /// extra row only says that there is a next page, whose cursor is the last item's key.
    pub fn from_overfetch(mut fetched: Vec<T>, limit: u32, key: impl Fn(&T) -> String) -> Self {
        let limit = limit as usize;
        let next = if fetched.len() > limit {
            fetched.truncate(limit);
            fetched.last().map(key)
        } else {
            None
        };
        Self {
            items: fetched,
            next,
        }
    }
}

/// The page size asked for: the default when absent, refused outside `1..=MAX_PAGE`.
pub fn page_size(limit: Option<u32>) -> Result<u32, ApiError> {
    match limit {
        None => Ok(DEFAULT_PAGE),
        Some(n) if (1..=MAX_PAGE).contains(&n) => Ok(n),
        Some(n) => Err(ApiError::BadRequest(format!(
            "limit {n} is outside 1..={MAX_PAGE}"
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_overfetched_row_makes_the_last_kept_item_the_cursor() {
        let page = Page::from_overfetch(vec![1, 2, 3], 2, ToString::to_string);
        assert_eq!(page.items, vec![1, 2]);
        assert_eq!(page.next.as_deref(), Some("2"));
        let last = Page::from_overfetch(vec![1, 2], 2, ToString::to_string);
        assert_eq!(last.items, vec![1, 2]);
        assert_eq!(last.next, None);
    }

    #[test]
    fn page_sizes_outside_the_cap_are_refused() {
        assert_eq!(page_size(None).ok(), Some(DEFAULT_PAGE));
        assert_eq!(page_size(Some(MAX_PAGE)).ok(), Some(MAX_PAGE));
        for n in [0, MAX_PAGE + 1] {
            match page_size(Some(n)) {
                Err(ApiError::BadRequest(message)) => {
                    assert_eq!(message, format!("limit {n} is outside 1..={MAX_PAGE}"));
                }
                other => panic!("limit {n} gave {other:?}, not a 400 naming the limit"),
            }
        }
    }
}
